"""P(4): conversions (against Pinocchio), consistency, metric, Bregman divergence, exponential
step, trace representation and the wrench regressor."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from strategies import (
    bodies,
    generic_vectors6,
    invertible4,
    params_vectors,
    poses,
    spd4,
    symmetric4,
    vectors,
)

from amgc.errors import InputError, InputTypeError
from amgc.lie import pseudo_inertia as pi
from amgc.lie.pseudo_inertia import InertiaError
from amgc.lie.se3 import Ad_inv, ad

FAST = settings(max_examples=40, deadline=None)
#: Pinocchio orders spatial quantities (linear, angular); we use (angular, linear).
PERM = np.r_[3:6, 0:3]


def from_pin(M_pin: np.ndarray) -> np.ndarray:
    """Pinocchio's (linear, angular) 6x6 matrix in our (angular, linear) order."""
    return M_pin[np.ix_(PERM, PERM)]


def a_body() -> tuple[float, np.ndarray, np.ndarray]:
    I_c = np.array([[1.0, 0.1, 0.2], [0.1, 2.0, 0.3], [0.2, 0.3, 2.5]])
    return 2.0, np.array([0.1, -0.2, 0.3]), I_c


# ------------------------------------------------------------------------------ conversions


@FAST
@given(params_vectors())
def test_round_trips(phi):
    M = pi.spatial_from_params(phi)
    L = pi.pseudo_from_params(phi)
    np.testing.assert_allclose(pi.params_from_spatial(M), phi, atol=1e-14)
    np.testing.assert_allclose(pi.params_from_pseudo(L), phi, atol=1e-14)
    np.testing.assert_allclose(pi.pseudo_from_spatial(M), L, atol=1e-14)
    np.testing.assert_allclose(pi.spatial_from_pseudo(L), M, atol=1e-14)
    np.testing.assert_array_equal(M, M.T)
    np.testing.assert_array_equal(L, L.T)


@FAST
@given(symmetric4(3.0))
def test_every_symmetric_matrix_is_a_pseudo_inertia_of_some_params(S):
    np.testing.assert_allclose(pi.pseudo_from_params(pi.params_from_pseudo(S)), S, atol=1e-14)


def test_parameter_ordering_is_pinocchios():
    m, c, Ic = a_body()
    phi = pi.params_from_spatial(pi.spatial_inertia(m, c, Ic))
    I_O = Ic + m * (c @ c * np.eye(3) - np.outer(c, c))
    expected = [m, *(m * c), I_O[0, 0], I_O[0, 1], I_O[1, 1], I_O[0, 2], I_O[1, 2], I_O[2, 2]]
    np.testing.assert_allclose(phi, expected, atol=1e-14)


@FAST
@given(bodies())
def test_agreement_with_pinocchio(body):
    m, c, Ic = body
    I_pin = pin.Inertia(m, c, Ic)
    M = pi.spatial_inertia(m, c, Ic)
    phi = I_pin.toDynamicParameters()
    np.testing.assert_allclose(pi.params_from_spatial(M), phi, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(M, from_pin(I_pin.matrix()), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(pi.spatial_from_params(phi), from_pin(I_pin.matrix()), atol=1e-11)
    np.testing.assert_allclose(
        pi.pseudo_from_params(phi), pin.PseudoInertia.FromInertia(I_pin).toMatrix(), atol=1e-11
    )


@FAST
@given(params_vectors(), st.floats(0.1, 10.0))
def test_from_dynamic_parameters_matches_pinocchio(phi, m):
    phi = np.r_[m, phi[1:]]  # Pinocchio divides h by m
    I_pin = pin.Inertia.FromDynamicParameters(phi)
    np.testing.assert_allclose(pi.spatial_from_params(phi), from_pin(I_pin.matrix()), atol=1e-12)


@FAST
@given(bodies(), poses())
def test_transform_spatial_inertia(body, T_ab):
    m, c, Ic = body
    M_b = pi.spatial_inertia(m, c, Ic)
    M_a = pi.transform_spatial_inertia(M_b, T_ab)
    # Pinocchio: aMb.act(I_b) is the inertia expressed in frame a
    aMb = pin.SE3(T_ab[:3, :3], T_ab[:3, 3])
    np.testing.assert_allclose(M_a, from_pin(aMb.act(pin.Inertia(m, c, Ic)).matrix()), atol=1e-9)
    # kinetic energy is frame independent: V_b = Ad_{T_ab}^{-1} V_a
    V_a = np.linspace(-1.0, 1.0, 6)
    V_b = Ad_inv(T_ab) @ V_a
    assert np.isclose(V_a @ M_a @ V_a, V_b @ M_b @ V_b, rtol=1e-10)
    # the body stays the same body (same mass, still consistent)
    assert np.isclose(M_a[5, 5], m)
    assert pi.is_physically_consistent(M_a)


def test_transform_by_a_pure_translation_is_the_parallel_axis_theorem():
    m, c, Ic = a_body()
    p = np.array([0.5, -1.0, 2.0])
    T = np.eye(4)
    T[:3, 3] = p
    np.testing.assert_allclose(
        pi.transform_spatial_inertia(pi.spatial_inertia(m, c, Ic), T),
        pi.spatial_inertia(m, c + p, Ic),
        atol=1e-12,
    )


# ------------------------------------------------------------------------------ consistency


@FAST
@given(bodies())
def test_valid_bodies_are_physically_consistent(body):
    M = pi.spatial_inertia(*body)
    assert pi.is_physically_consistent(M)
    assert pi.is_physically_consistent(pi.pseudo_from_spatial(M))


def test_point_mass_is_accepted_but_only_semi_definite():
    M = pi.spatial_inertia(1.0, np.array([0.0, 0.0, 1.0]), np.zeros((3, 3)))
    L = pi.pseudo_from_spatial(M)
    assert np.linalg.eigvalsh(L)[0] > -1e-14
    assert not pi.is_physically_consistent(M, tol=1e-12)


def test_inconsistent_parameters_are_detected():
    m, c, Ic = a_body()
    phi = pi.params_from_spatial(pi.spatial_inertia(m, c, Ic))
    negative_mass = phi.copy()
    negative_mass[0] = -1.0
    assert not pi.is_physically_consistent(pi.spatial_from_params(negative_mass))
    assert not pi.is_physically_consistent(pi.pseudo_from_params(negative_mass))
    # rotational inertia about the COM violating the triangle inequality, built by hand
    bad = np.concatenate([[1.0], np.zeros(3), [0.1, 0.0, 0.1, 0.0, 0.0, 0.5]])
    assert not pi.is_physically_consistent(pi.spatial_from_params(bad))
    # consistent body, tolerance
    L = pi.pseudo_from_params(phi)
    lam_min = np.linalg.eigvalsh(L)[0]
    assert pi.is_physically_consistent(L, tol=0.5 * lam_min)
    assert not pi.is_physically_consistent(L, tol=2.0 * lam_min)


def test_is_physically_consistent_false_for_non_symmetric_or_unstructured():
    L = np.eye(4)
    L[0, 1] = 0.5
    assert not pi.is_physically_consistent(L)
    M = pi.spatial_inertia(*a_body())
    M[3, 3] += 0.1  # lower-right block no longer m * 1
    assert not pi.is_physically_consistent(M)


def test_spatial_inertia_rejects_negative_or_zero_mass():
    _, c, Ic = a_body()
    with pytest.raises(InertiaError, match=r"mass: expected a positive mass \[kg\], got -1.0"):
        pi.spatial_inertia(-1.0, c, Ic)
    with pytest.raises(InertiaError, match="mass: expected a positive mass"):
        pi.spatial_inertia(0.0, c, Ic)


def test_spatial_inertia_rejects_triangle_inequality_violation():
    with pytest.raises(InertiaError, match="inertia_com: expected principal moments satisfying"):
        pi.spatial_inertia(1.0, np.zeros(3), np.diag([0.1, 0.1, 0.5]))
    # the violation is detected in any axes
    R = pin.rpy.rpyToMatrix(0.3, -0.2, 1.1)
    with pytest.raises(InertiaError, match="triangle inequality"):
        pi.spatial_inertia(1.0, np.zeros(3), R @ np.diag([0.1, 0.5, 0.1]) @ R.T)


def test_spatial_inertia_rejects_indefinite_or_non_symmetric_inertia():
    with pytest.raises(InertiaError, match="inertia_com: expected a positive semi-definite"):
        pi.spatial_inertia(1.0, np.zeros(3), np.diag([-0.1, 0.2, 0.2]))
    bad = np.diag([0.1, 0.2, 0.2])
    bad[0, 1] = 0.05
    with pytest.raises(InertiaError, match="inertia_com: expected a symmetric"):
        pi.spatial_inertia(1.0, np.zeros(3), bad)


def test_spatial_inertia_accepts_boundary_bodies():
    # thin disc: I_z = I_x + I_y exactly (on the boundary of the triangle inequality)
    M = pi.spatial_inertia(2.0, np.zeros(3), np.diag([0.25, 0.25, 0.5]))
    assert np.linalg.eigvalsh(pi.pseudo_from_spatial(M))[0] > -1e-14


# ------------------------------------------------------------------------------ metric


@FAST
@given(spd4(), spd4(), invertible4())
def test_distance_is_symmetric_and_affine_invariant(L1, L2, A):
    d = pi.affine_invariant_distance(L1, L2)
    assert d >= 0.0
    assert np.isclose(d, pi.affine_invariant_distance(L2, L1), rtol=1e-9, atol=1e-12)
    d_A = pi.affine_invariant_distance(A @ L1 @ A.T, A @ L2 @ A.T)
    assert np.isclose(d, d_A, rtol=1e-7, atol=1e-9)
    assert pi.affine_invariant_distance(L1, L1) < 1e-7


@FAST
@given(spd4(), spd4(), spd4())
def test_distance_triangle_inequality(L1, L2, L3):
    d12 = pi.affine_invariant_distance(L1, L2)
    d23 = pi.affine_invariant_distance(L2, L3)
    d13 = pi.affine_invariant_distance(L1, L3)
    assert d13 <= d12 + d23 + 1e-9


@FAST
@given(spd4(), symmetric4(), symmetric4(), invertible4())
def test_inner_product_is_affine_invariant_and_positive(L, X, Y, A):
    g = pi.affine_invariant_inner(L, X, Y)
    direct = 0.5 * np.trace(np.linalg.solve(L, X) @ np.linalg.solve(L, Y))
    assert np.isclose(g, direct, rtol=1e-8, atol=1e-10)
    assert np.isclose(g, pi.affine_invariant_inner(L, Y, X), rtol=1e-10, atol=1e-12)
    gA = pi.affine_invariant_inner(A @ L @ A.T, A @ X @ A.T, A @ Y @ A.T)
    assert np.isclose(g, gA, rtol=1e-6, atol=1e-8)
    assert pi.affine_invariant_inner(L, X, X) >= 0.0


@FAST
@given(spd4(1.0), symmetric4(), st.floats(0.01, 2.0))
def test_distance_along_the_exponential_geodesic(L, D, t):
    # d(L, Exp_L(t D)) = t ||L^-1/2 D L^-1/2||_F = t sqrt(2 G_L(D, D))  (G with the paper's 1/2)
    # Keep the step's spectral norm <= 10 so that Exp_L(t D) stays well conditioned (<~1e10).
    s, U = np.linalg.eigh(L)
    Li_half = (U / np.sqrt(s)) @ U.T
    D = D * min(1.0, 10.0 / max(t * np.linalg.norm(Li_half @ D @ Li_half, 2), 1e-300))
    L_t = pi.spd_exp_step(L, D, t)
    expected = t * np.sqrt(2.0 * pi.affine_invariant_inner(L, D, D))
    assert np.isclose(pi.affine_invariant_distance(L, L_t), expected, rtol=1e-7, atol=1e-9)


# ------------------------------------------------------------------------------ Bregman


@FAST
@given(spd4(), spd4(), st.floats(0.1, 10.0))
def test_bregman_is_non_negative_and_zero_only_at_equality(L, L_hat, gamma):
    d = pi.bregman_logdet(L, L_hat, gamma)
    assert d >= 0.0
    assert pi.bregman_logdet(L, L, gamma) == 0.0
    if np.max(np.abs(L - L_hat)) > 1e-6 * np.max(np.abs(L)):
        assert d > 0.0


@FAST
@given(spd4(1.0), symmetric4(), st.sampled_from([1e-2, 1e-4, 1e-6]))
def test_bregman_is_strictly_positive_for_tiny_differences(L, X, eps):
    # second order in the difference: d_h(L + eps X || L) ~ eps^2 * G_L(X, X) (paper's Metric)
    assume(np.max(np.abs(X)) > 1e-3)
    L2 = L + eps * X
    assume(np.linalg.eigvalsh(L2)[0] > 0.0)
    d = pi.bregman_logdet(L2, L)
    assert d > 0.0
    assert np.isclose(d, eps**2 * pi.affine_invariant_inner(L, X, X), rtol=50 * eps + 1e-6)


@FAST
@given(spd4(), spd4(), invertible4(), st.floats(0.1, 10.0))
def test_bregman_is_affine_invariant(L, L_hat, A, gamma):
    d = pi.bregman_logdet(L, L_hat, gamma)
    d_A = pi.bregman_logdet(A @ L @ A.T, A @ L_hat @ A.T, gamma)
    assert np.isclose(d, d_A, rtol=1e-6, atol=1e-9)


@FAST
@given(spd4(1.0), spd4(1.0), st.floats(0.1, 10.0))
def test_bregman_matches_the_determinant_formula(L, L_hat, gamma):
    # paper eq. Bregman, evaluated directly (fine for well-conditioned matrices)
    direct = gamma * (
        np.log(np.linalg.det(L_hat) / np.linalg.det(L)) + np.trace(np.linalg.solve(L_hat, L)) - 4.0
    )
    assert np.isclose(pi.bregman_logdet(L, L_hat, gamma), direct, rtol=1e-8, atol=1e-10)


@FAST
@given(spd4(), spd4())
def test_bregman_eigenvalues_and_lambda_max(L, L_hat):
    lam = pi.bregman_eigenvalues(L, L_hat)
    assert lam.shape == (4,)
    assert np.all(lam > 0.0)
    ref = np.sort(np.linalg.eigvals(np.linalg.solve(L_hat, L)).real)
    np.testing.assert_allclose(lam, ref, rtol=1e-7)
    assert pi.lambda_max_ratio(L, L_hat) == lam[-1]
    # d_h = sum phi(lambda_j) with phi(l) = l - 1 - log l (paper eqs. d_h lam, phi)
    direct = np.sum(lam - 1.0 - np.log(lam))
    assert np.isclose(pi.bregman_logdet(L, L_hat), direct, rtol=1e-9, atol=1e-12)


def test_bregman_is_not_symmetric():
    L = np.diag([1.0, 1.0, 1.0, 1.0])
    L_hat = np.diag([2.0, 1.0, 1.0, 1.0])
    assert not np.isclose(pi.bregman_logdet(L, L_hat), pi.bregman_logdet(L_hat, L))
    # lambda = 1/2: -log(1/2) + 1/2 - 1
    assert np.isclose(pi.bregman_logdet(L, L_hat), np.log(2.0) - 0.5)


# ------------------------------------------------------------------------------ steps on P(4)


def test_exp_step_stays_spd_where_euler_does_not():
    m, c, Ic = a_body()
    L = pi.pseudo_from_spatial(pi.spatial_inertia(m, c, Ic))
    # a non-commuting direction: shrink the mass entry hard, with a coupling term
    D = np.zeros((4, 4))
    D[3, 3] = -10.0
    D[0, 3] = D[3, 0] = 1.0
    dt = 1.0
    assert np.linalg.eigvalsh(pi.euler_step(L, D, dt))[0] < 0.0
    L_new = pi.spd_exp_step(L, D, dt)
    np.testing.assert_array_equal(L_new, L_new.T)
    assert np.linalg.eigvalsh(L_new)[0] > 0.0
    assert pi.is_physically_consistent(L_new)
    # and along -L with a huge step: Exp_L(-t L) = e^{-t} L, Euler gives (1 - t) L
    for t in [2.0, 10.0, 50.0]:
        np.testing.assert_allclose(pi.spd_exp_step(L, -L, t), np.exp(-t) * L, rtol=1e-9)
        assert np.linalg.eigvalsh(pi.euler_step(L, -L, t))[-1] < 0.0


@FAST
@given(spd4(1.0), symmetric4(), st.floats(1.0, 20.0), st.floats(0.5, 15.0))
def test_exp_step_is_spd_for_large_steps(L, D, dt, r):
    # scale D so that the step dt L^-1/2 D L^-1/2 has spectral norm r (up to 15: L_new keeps a
    # condition number far below 1e16, so it is numerically SPD too)
    s, U = np.linalg.eigh(L)
    Li_half = (U / np.sqrt(s)) @ U.T
    norm = np.linalg.norm(Li_half @ D @ Li_half, 2)
    assume(norm > 1e-3)
    D = D * (r / (dt * norm))
    L_new = pi.spd_exp_step(L, D, dt)
    assert np.all(np.isfinite(L_new))
    np.testing.assert_array_equal(L_new, L_new.T)
    # positive definite: a Cholesky factorisation exists
    np.linalg.cholesky(L_new)


@FAST
@given(spd4(1.0), symmetric4())
def test_exp_step_agrees_with_euler_to_first_order(L, D):
    # Exp_L(dt D) = L + dt D + dt^2/2 D L^-1 D + O(dt^3)
    second = 0.5 * D @ np.linalg.solve(L, D)
    second = 0.5 * (second + second.T)
    scale = 1.0 + np.max(np.abs(second))
    for dt in [1e-3, 1e-4]:
        diff = pi.spd_exp_step(L, D, dt) - pi.euler_step(L, D, dt)
        assert np.max(np.abs(diff)) <= 10 * dt**2 * scale
        np.testing.assert_allclose(diff, dt**2 * second, atol=dt**3 * 1e4 * scale + 1e-13)


def test_exp_step_rejects_steps_that_overflow():
    match = r"dt: expected a step with \|eig\(dt L\^-1/2 D L\^-1/2\)\| <= 700"
    with pytest.raises(InertiaError, match=match):
        pi.spd_exp_step(np.eye(4), np.eye(4), 1e3)
    with pytest.raises(InertiaError, match="dt: expected a step"):
        pi.spd_exp_step(np.eye(4), -np.eye(4), 1e3)


def test_exp_step_with_zero_step_or_direction_is_identity():
    L = pi.pseudo_from_spatial(pi.spatial_inertia(*a_body()))
    np.testing.assert_allclose(pi.spd_exp_step(L, np.eye(4), 0.0), L, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(pi.spd_exp_step(L, np.zeros((4, 4)), 5.0), L, rtol=1e-13, atol=1e-15)
    np.testing.assert_array_equal(pi.euler_step(L, np.eye(4), 0.0), L)


# ------------------------------------------------------------------------------ trace repr.


@FAST
@given(params_vectors(), vectors(10, 2.0))
def test_trace_representation_identity(phi, g):
    Lg = pi.trace_representation(g)
    np.testing.assert_array_equal(Lg, Lg.T)
    assert np.isclose(np.trace(pi.pseudo_from_params(phi) @ Lg), g @ phi, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(pi.functional_from_trace_matrix(Lg), g, atol=1e-14)


@FAST
@given(symmetric4(2.0))
def test_functional_from_trace_matrix_inverts(S):
    back = pi.trace_representation(pi.functional_from_trace_matrix(S))
    np.testing.assert_allclose(back, S, atol=1e-14)


def test_trace_representation_is_a_linear_bijection():
    G = np.array([pi.trace_representation(e)[np.triu_indices(4)] for e in np.eye(10)])
    assert np.linalg.matrix_rank(G) == 10


@FAST
@given(spd4(1.0), generic_vectors6(), generic_vectors6(), generic_vectors6(), generic_vectors6())
def test_trace_pairing_equals_regressor_power(L, s, V, W, A):
    # docs/BENCHMARK.md §2, M_adapt: tr(L Lhat) = s^T Y(V, V^r, A^r) phi(L) with Lhat = trace_representation(Y^T s)
    Y = pi.wrench_regressor(A, V, W)
    Lhat = pi.trace_representation(Y.T @ s)
    phi = pi.params_from_pseudo(L)
    assert np.isclose(np.trace(L @ Lhat), s @ (Y @ phi), rtol=1e-10, atol=1e-10)


# ------------------------------------------------------------------------------ regressor


@FAST
@given(params_vectors(), generic_vectors6(), generic_vectors6(), generic_vectors6())
def test_wrench_regressor_definition(phi, A, V, W):
    M = pi.spatial_from_params(phi)
    Y = pi.wrench_regressor(A, V, W)
    assert Y.shape == (6, 10)
    np.testing.assert_allclose(Y @ phi, M @ A - ad(V).T @ (M @ W), atol=1e-11)
    # column k is the wrench of the k-th unit parameter vector
    for k, e in enumerate(np.eye(10)):
        Me = pi.spatial_from_params(e)
        np.testing.assert_allclose(Y[:, k], Me @ A - ad(V).T @ (Me @ W), atol=1e-13)


@FAST
@given(bodies(), generic_vectors6(), generic_vectors6())
def test_wrench_regressor_matches_pinocchio_body_regressor(body, V, Vdot):
    # Euler-Poincare net wrench M Vdot - ad_V^T M V = Y(Vdot, V, V) phi
    Y = pi.wrench_regressor(Vdot, V, V)
    Y_pin = pin.bodyRegressor(pin.Motion(V[3:], V[:3]), pin.Motion(Vdot[3:], Vdot[:3]))
    np.testing.assert_allclose(Y, Y_pin[PERM], atol=1e-12)
    phi = pin.Inertia(*body).toDynamicParameters()
    M = pi.spatial_inertia(*body)
    np.testing.assert_allclose(Y @ phi, M @ Vdot - ad(V).T @ (M @ V), rtol=1e-10, atol=1e-9)


# ------------------------------------------------------------------------------ bad input

GOOD_L = np.diag([1.0, 2.0, 3.0, 4.0])


NAN10, NAN6 = np.full(10, np.nan), np.full(6, np.nan)
UPPER = np.triu(np.ones((4, 4)))  # not symmetric
Z6 = np.zeros(6)
SPD = r"expected a symmetric positive-definite 4x4 pseudo-inertia, got smallest eigenvalue"
BAD_INPUT = [
    # (function, args, kwargs, expected message)
    (pi.spatial_from_params, (np.zeros(9),), {}, r"phi: expected .* \(10,\), got shape \(9,\)"),
    (pi.pseudo_from_params, (NAN10,), {}, "phi: expected finite entries, got 10 NaN/inf"),
    (pi.params_from_pseudo, (np.zeros((3, 3)),), {}, r"L: expected .*, got shape \(3, 3\)"),
    (pi.params_from_pseudo, (UPPER,), {}, "L: expected a symmetric 4x4 pseudo-inertia"),
    (pi.params_from_spatial, (np.eye(5),), {}, r"M: expected .* shape \(6, 6\)"),
    (pi.params_from_spatial, (np.diag([1, 1, 1, 1, 2, 3.0]),), {}, r"M: expected .*not m\*1"),
    (pi.spatial_inertia, (1.0, np.zeros(2), np.eye(3)), {}, r"com: expected .* shape \(3,\)"),
    (pi.spatial_inertia, (np.nan, np.zeros(3), np.eye(3)), {}, "mass: expected a positive mass"),
    (pi.spatial_inertia, (1.0, np.zeros(3), np.eye(2)), {}, r"inertia_com: expected .*\(3, 3\)"),
    (pi.transform_spatial_inertia, (np.eye(6), 2 * np.eye(4)), {}, "T_ab: expected a homogeneous"),
    (pi.affine_invariant_distance, (GOOD_L, -GOOD_L), {}, f"L2: {SPD} -4"),
    (pi.affine_invariant_distance, (np.diag([1, -0.32, 1, 1]), GOOD_L), {}, f"L1: {SPD} -3.2e-01"),
    (pi.bregman_logdet, (GOOD_L, np.zeros((4, 4))), {}, f"L_hat: {SPD} 0.0e"),
    (pi.bregman_logdet, (GOOD_L, GOOD_L), {"gamma": -1.0}, "gamma: expected a positive weight"),
    (pi.bregman_eigenvalues, (np.full((4, 4), np.inf), GOOD_L), {}, "L: expected finite entries"),
    (pi.lambda_max_ratio, (GOOD_L, np.ones(4)), {}, r"L_hat: expected .* got shape \(4,\)"),
    (pi.affine_invariant_inner, (GOOD_L, UPPER, GOOD_L), {}, "X: expected a symmetric"),
    (pi.affine_invariant_inner, (GOOD_L, GOOD_L, UPPER), {}, "Y: expected a symmetric"),
    (pi.affine_invariant_inner, (-GOOD_L, GOOD_L, GOOD_L), {}, f"L: {SPD}"),
    (pi.spd_exp_step, (GOOD_L, np.zeros((4, 3)), 0.1), {}, r"D: expected .* shape \(4, 4\)"),
    (pi.spd_exp_step, (GOOD_L, GOOD_L, np.inf), {}, "dt: expected a finite step"),
    (pi.spd_exp_step, (np.diag([1.0, 1, 1, 0]), GOOD_L, 0.1), {}, f"L: {SPD} 0.0e\\+00"),
    (pi.euler_step, (GOOD_L, GOOD_L, np.zeros(2)), {}, r"dt: expected .* \(a scalar\)"),
    (pi.euler_step, (UPPER, GOOD_L, 0.1), {}, "L: expected a symmetric"),
    (pi.trace_representation, (np.zeros(6),), {}, r"g: expected .* shape \(10,\)"),
    (pi.functional_from_trace_matrix, (UPPER,), {}, "Lg: expected a symmetric"),
    (pi.wrench_regressor, (Z6, np.zeros(5), Z6), {}, r"V: expected .* shape \(6,\)"),
    (pi.wrench_regressor, (Z6, Z6, NAN6), {}, "W: expected finite"),
    (pi.wrench_regressor, (np.zeros((6, 1)), Z6, Z6), {}, r"A: expected .* shape \(6,\)"),
    (pi.is_physically_consistent, (np.eye(5),), {}, r"L_or_M: expected .* shape \(4, 4\)"),
    (pi.is_physically_consistent, (np.full((6, 6), np.nan),), {}, "L_or_M: expected finite"),
]


@pytest.mark.parametrize(
    "func, args, kwargs, match",
    BAD_INPUT,
    ids=[f"{case[0].__name__}-{i}" for i, case in enumerate(BAD_INPUT)],
)
def test_bad_input_raises_clear_errors(func, args, kwargs, match):
    with pytest.raises(InertiaError, match=match):
        func(*args, **kwargs)


def test_inertia_error_is_a_value_error_and_an_amgc_input_error():
    assert issubclass(InertiaError, ValueError)
    assert issubclass(InertiaError, InputError)


def test_non_numeric_input_is_a_type_error():
    with pytest.raises(InputTypeError, match="phi: expected a numeric"):
        pi.spatial_from_params(["a"] * 10)
    with pytest.raises(TypeError, match="mass: expected a positive mass"):
        pi.spatial_inertia("heavy", np.zeros(3), np.eye(3))


def test_symmetry_tolerance_is_relative():
    # a 1e-12 relative asymmetry on a large matrix is accepted (and symmetrised) ...
    L = 1e6 * np.diag([1.0, 2.0, 3.0, 4.0])
    L[0, 1] += 1e-7
    back = pi.pseudo_from_params(pi.params_from_pseudo(L))
    np.testing.assert_array_equal(back, back.T)
    np.testing.assert_allclose(back, 0.5 * (L + L.T), rtol=1e-15)
    # ... a 1e-6 relative one is not, whatever the scale
    for scale in [1e-6, 1.0, 1e6]:
        L = scale * np.diag([1.0, 2.0, 3.0, 4.0])
        L[0, 1] += 4e-6 * scale
        with pytest.raises(InertiaError, match="L: expected a symmetric .* relative asymmetry"):
            pi.params_from_pseudo(L)
