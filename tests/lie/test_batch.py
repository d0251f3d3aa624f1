"""amgc.lie.batch: the batched SE(3) maps equal the single-sample functions row by row, in
every branch (small angle, generic, near pi)."""

from __future__ import annotations

import numpy as np

from amgc.lie import batch, se3, so3


def _poses(rng, angles):
    axes = rng.normal(size=(len(angles), 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    R = np.array([so3.exp_so3(a * t) for a, t in zip(axes, angles)])
    p = rng.normal(size=(len(angles), 3))
    return R, p


def test_log_se3_matches_se3_log_in_every_branch():
    rng = np.random.default_rng(3)
    angles = np.concatenate([[0.0, 1e-9, 5e-5, 0.99e-4, 1.01e-4, 1e-3, 1e-2],
                             rng.uniform(0.0, np.pi, 40),
                             [np.pi - 2e-3, np.pi - 0.5e-3, np.pi - 1e-7, np.pi]])
    R, p = _poses(rng, angles)
    out = batch.log_se3(R, p)
    for k in range(len(angles)):
        ref = se3.log(batch.make_poses(R[k], p[k]))
        assert np.allclose(out[k], ref, rtol=1e-12, atol=1e-12), (k, angles[k])
        # and it inverts exp (the log's defining property)
        assert np.allclose(se3.exp(out[k]), batch.make_poses(R[k], p[k]), atol=1e-11)


def test_right_jacobian_inv_apply_matches_the_matrix():
    rng = np.random.default_rng(4)
    eta = np.concatenate([rng.normal(size=(20, 6)) * 1e-5, rng.normal(size=(20, 6)) * 0.5])
    xi = rng.normal(size=(40, 6))
    out = batch.right_jacobian_inv_apply(eta, xi)
    for k in range(40):
        assert np.allclose(out[k], se3.right_jacobian_inv(eta[k]) @ xi[k], rtol=1e-12, atol=1e-13), k


def test_bracket_and_cross_broadcast():
    rng = np.random.default_rng(5)
    V, W = rng.normal(size=(7, 6)), rng.normal(size=(7, 6))
    for k in range(7):
        assert np.allclose(batch.bracket(V, W)[k], se3.bracket(V[k], W[k]), rtol=1e-14, atol=1e-14)
        assert np.allclose(batch.cross(V[k, :3], W[k, :3]), np.cross(V[k, :3], W[k, :3]))
