"""The compiled layer as a whole: one cache fingerprint over the package, invalidation of a
stale disk cache, the binding protocols, and no private names imported across packages."""

from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import amgc
from amgc.compiled import binding_covers, cache, jit_disabled_by_environment

SRC = Path(amgc.__file__).resolve().parent
JIT = not jit_disabled_by_environment()


# ----------------------------------------------------------------------------- fingerprint
def _copy_package(tmp_path: Path) -> Path:
    dst = tmp_path / "compiled"
    shutil.copytree(SRC / "compiled", dst, ignore=shutil.ignore_patterns("__pycache__"))
    return dst


def test_fingerprint_covers_every_file_of_the_package(tmp_path):
    pkg = _copy_package(tmp_path)
    fp = cache.fingerprint(pkg)
    assert fp == cache.fingerprint(pkg)
    for name in ("spatial.py", "linalg.py", "mgc.py", "layout.py"):
        f = pkg / name
        text = f.read_text()
        f.write_text(text + "\n# edited\n")
        assert cache.fingerprint(pkg) != fp, name
        f.write_text(text)
        assert cache.fingerprint(pkg) == fp, name
    (pkg / "extra.py").write_text("X = 1\n")
    assert cache.fingerprint(pkg) != fp


def test_fingerprint_covers_the_imported_constants(tmp_path):
    pkg = _copy_package(tmp_path)
    c = cache._constants()
    assert cache.fingerprint(pkg, c) == cache.fingerprint(pkg)
    bumped = (c[0] * 2,) + c[1:]
    assert cache.fingerprint(pkg, bumped) != cache.fingerprint(pkg, c)


def test_a_changed_kernel_file_invalidates_the_cache(tmp_path):
    """A cache directory stamped with one fingerprint: unchanged sources keep the cached
    kernels, an edit of one kernel file drops every one of them (not only that file's)."""
    pkg = _copy_package(tmp_path)
    cdir = tmp_path / "cache"
    cdir.mkdir()
    assert cache.invalidate_if_stale(cdir, cache.fingerprint(pkg)) is True  # no stamp yet
    entries = ["mgc.amgc_step_kernel-1.py311.nbi", "mgc.amgc_step_kernel-1.py311.1.nbc",
               "dynamics.rnea_kernel-3.py311.nbi", "loop.run_ticks-9.py311.nbi"]
    for e in entries:
        (cdir / e).write_bytes(b"cached")
    assert cache.invalidate_if_stale(cdir, cache.fingerprint(pkg)) is False
    assert sorted(p.name for p in cdir.glob("*.nb?")) == sorted(entries)
    spatial = pkg / "spatial.py"
    spatial.write_text(spatial.read_text() + "\n# an edit of a helper file\n")
    assert cache.invalidate_if_stale(cdir, cache.fingerprint(pkg)) is True
    assert list(cdir.glob("*.nb?")) == []
    assert (cdir / cache.STAMP).read_text().strip() == cache.fingerprint(pkg)


@pytest.mark.skipif(not JIT, reason="the JIT is disabled")
def test_kernels_compile_on_first_use_only():
    """Importing a kernel module compiles nothing; ``ready`` compiles the declared signature
    once and then refuses other argument types (the dispatcher is the type check)."""
    from amgc.compiled import benchmarks

    k = benchmarks.ctc_kernel
    assert cache.ready(k) is k and k.amgc_ready
    assert k.signatures == [tuple(k.amgc_signature.args)]
    with pytest.raises(TypeError):
        k(np.zeros((3, 59)), np.zeros(3), [0.0], [0.0], [0.0], [0.0], [0.0])
    assert len(k.signatures) == 1


@pytest.mark.skipif(not JIT, reason="the JIT is disabled")
def test_the_package_cache_is_stamped_with_the_current_fingerprint():
    from amgc.compiled import mgc  # noqa: F401  (imported: the check ran)

    directory = cache.cache_dir()
    if directory is None:
        pytest.skip("numba found no writable cache directory")
    assert (directory / cache.STAMP).read_text().strip() == cache.fingerprint()
    assert cache.ensure_fresh() in (True, False)  # once per process: no second invalidation
    assert cache.invalidate_if_stale(directory, cache.fingerprint()) is False


@pytest.mark.slow
@pytest.mark.skipif(not JIT, reason="the JIT is disabled")
def test_end_to_end_a_stale_cache_is_recompiled(tmp_path):
    """A copy of the package: the first use compiles and caches a kernel, the second loads it;
    editing a helper file that numba's own per-file stamp would not notice (``linalg.py``,
    inlined into ``dynamics.py``'s kernels) makes the next use compile again."""
    root = tmp_path / "src"
    shutil.copytree(SRC, root / "amgc", ignore=shutil.ignore_patterns("__pycache__"))
    env = dict(os.environ, PYTHONPATH=str(root))
    env.pop("NUMBA_CACHE_DIR", None)
    code = "from amgc.compiled import cache, dynamics; cache.ready(dynamics.rnea_kernel)"
    first = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert "compiling kernels (once): dynamics.rnea_kernel" in first.stderr
    second = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert "compiling" not in second.stderr
    linalg = root / "amgc" / "compiled" / "linalg.py"
    linalg.write_text(linalg.read_text() + "\n# a change in an inlined helper\n")
    third = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert "compiling kernels (once): dynamics.rnea_kernel" in third.stderr


# ----------------------------------------------------------------------------- protocols
@pytest.mark.skipif(not JIT, reason="the JIT is disabled")
@pytest.mark.parametrize("name", ["mgc", "amgc", "ctc", "vdc", "gic", "slotine-li", "lee-natural"])
def test_every_compiled_controller_exposes_its_tick_one_way(name):
    from amgc.control.base import CompiledTick, compiled_tick_applies
    from amgc.control.registry import make_controller
    from amgc.model.robots import heavy_duty_4r

    robot = heavy_duty_4r()
    ctrl = make_controller(name, robot)
    tick = ctrl.compiled_tick()
    assert isinstance(tick, CompiledTick) and compiled_tick_applies(ctrl)
    assert tick.S.ndim == 1 and tick.P.ndim == 2
    assert np.shares_memory(ctrl.tau, tick.S)
    for v in ctrl.diagnostics().values():
        assert np.shares_memory(v, tick.S)
    n = robot.dof
    q = np.full(n, 0.1)
    z = np.zeros(n)
    ctrl.reset()
    assert tick.step(tick.P, tick.S, q, z, z, z, z) == 0
    tau = ctrl.tau.copy()
    ctrl.reset()
    assert np.array_equal(ctrl.step(0.0, q, z, z, z, z), tau)
    ctrl.reset()
    assert np.allclose(tick.finish(0.0, -1, q, z, z, z, z), tau, rtol=1e-10, atol=1e-9)  # retry / reference


def test_a_subclass_changing_the_law_is_not_covered():
    class Base:
        def compiled_tick(self):
            return None

        def step_reference(self):
            return 1

    class Same(Base):
        pass

    class Changed(Base):
        def step_reference(self):
            return 2

    class Declared(Changed):
        compiled_tick = Base.compiled_tick

    assert binding_covers(Base(), "compiled_tick", ("step_reference",))
    assert binding_covers(Same(), "compiled_tick", ("step_reference",))
    assert not binding_covers(Changed(), "compiled_tick", ("step_reference",))
    assert binding_covers(Declared(), "compiled_tick", ("step_reference",))
    assert not binding_covers(object(), "compiled_tick", ("step_reference",))


@pytest.mark.skipif(not JIT, reason="the JIT is disabled")
def test_the_native_plant_exposes_its_compiled_step():
    from amgc.model.robots import heavy_duty_4r
    from amgc.sim.plants import CompiledPlant, make_plant

    robot = heavy_duty_4r()
    plant = make_plant("native", robot, damping=0.5)
    cp = plant.compiled_plant()
    assert isinstance(cp, CompiledPlant) and cp.substeps == plant.substeps
    plant.reset(np.full(robot.dof, 0.2))
    assert np.array_equal(cp.q, plant.q)  # the live state
    assert np.array_equal(cp.viscous, np.full(robot.dof, 0.5))
    assert make_plant("native", robot, friction_coulomb=1.0).compiled_plant() is None
    plant.set_time(0.25)
    assert plant.time == 0.25


# ----------------------------------------------------------------------------- private names
def _private_imports() -> list[str]:
    """``from amgc.<pkg>... import _name`` in a module of another package of amgc."""
    found = []
    for f in sorted(SRC.rglob("*.py")):
        parts = f.relative_to(SRC.parent).with_suffix("").parts
        pkg = parts[1] if len(parts) > 2 else None
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("amgc."):
                src_parts = node.module.split(".")
                if src_parts[1] == pkg or not (SRC / src_parts[1]).is_dir():
                    continue  # the same package, or a module of the root package (amgc._validation)
                for alias in node.names:
                    if alias.name.startswith("_") or any(p.startswith("_") for p in src_parts[2:]):
                        found.append(f"{f.relative_to(SRC.parent)}:{node.lineno}: {node.module}.{alias.name}")
    return found


def test_no_module_imports_another_packages_private_names():
    assert _private_imports() == []


def test_the_private_import_check_can_fail(tmp_path, monkeypatch):
    root = tmp_path / "amgc"
    (root / "a").mkdir(parents=True)
    (root / "b").mkdir()
    (root / "b" / "m.py").write_text("from amgc.a.x import _hidden\n")
    (root / "a" / "x.py").write_text("from amgc.a.y import _ok\n")
    monkeypatch.setattr(sys.modules[__name__], "SRC", root)
    assert _private_imports() == ["amgc/b/m.py:1: amgc.a.x._hidden"]


def _numba_outside(root: Path) -> list[str]:
    """Files under ``root`` (the ``amgc`` source tree) outside ``compiled/`` that compile
    something with numba (``njit``/``jit``/``cfunc``/``vectorize`` called or used as decorator)."""
    found = []
    for f in sorted(root.rglob("*.py")):
        if f.relative_to(root).parts[0] == "compiled":
            continue
        tree = ast.parse(f.read_text())
        for node in ast.walk(tree):
            if isinstance(node, (ast.ImportFrom, ast.Import)):
                names = [a.name for a in node.names]
                mod = getattr(node, "module", None) or ""
                if (mod == "numba" and any(n in ("njit", "jit", "cfunc", "vectorize") for n in names)):
                    found.append(f"{f.relative_to(root.parent)}:{node.lineno}")
    return found


def test_every_numba_kernel_lives_in_the_compiled_layer():
    assert _numba_outside(SRC) == []


def test_the_numba_outside_check_can_fail(tmp_path):
    root = tmp_path / "amgc"
    (root / "hardware").mkdir(parents=True)
    (root / "compiled").mkdir()
    (root / "hardware" / "s.py").write_text("def f():\n    from numba import njit\n    return njit(f)\n")
    (root / "compiled" / "k.py").write_text("from numba import njit\n")
    assert _numba_outside(root) == ["amgc/hardware/s.py:2"]


# ----------------------------------------------------------------------------- a second process
_ELSEWHERE_CODE = """
import sys
from amgc.compiled import cache, loop
handed = cache.compile_elsewhere(["loop.no_power_flow"])
again = cache.compile_elsewhere(["loop.no_power_flow"])  # handed over already: not twice
k = cache.ready(loop.no_power_flow)
hits = sum(k.stats.cache_hits.values())
print(handed, again, hits, k.amgc_ready, cache.is_cached("loop.no_power_flow"))
"""


@pytest.mark.skipif(not JIT, reason="the JIT is disabled")
def test_a_kernel_compiled_in_a_second_process_is_loaded_from_the_cache(tmp_path):
    """``compile_elsewhere`` hands a kernel to a second process; ``ready`` waits for it and
    loads it from the (fresh) disk cache instead of compiling it again."""
    env = dict(os.environ, PYTHONPATH=str(SRC.parent), NUMBA_CACHE_DIR=str(tmp_path / "numba"),
               AMGC_COMPILE_ELSEWHERE="1")  # whatever the load of the machine running the tests
    run = subprocess.run([sys.executable, "-c", _ELSEWHERE_CODE], env=env, capture_output=True, text=True,
                         check=True)
    assert run.stdout.split() == ["['loop.no_power_flow']", "[]", "1", "True", "True"], run.stdout + run.stderr
    assert "compiling kernels (once): loop.no_power_flow in a second process" in run.stderr
    assert "compiled in a second process" in run.stderr or "in a second process (cached" in run.stderr
    # switched off: nothing is handed over, the kernel compiles here
    off = subprocess.run([sys.executable, "-c", _ELSEWHERE_CODE], capture_output=True, text=True, check=True,
                         env=dict(env, AMGC_COMPILE_ELSEWHERE="0", NUMBA_CACHE_DIR=str(tmp_path / "numba-off")))
    assert off.stdout.split() == ["[]", "[]", "0", "True", "True"], off.stdout + off.stderr
    assert "second process" not in off.stderr


@pytest.mark.skipif(not JIT, reason="the JIT is disabled")
def test_compile_elsewhere_refuses_what_is_not_a_kernel(monkeypatch):
    monkeypatch.setenv("AMGC_COMPILE_ELSEWHERE", "1")  # past the load check, to the names
    with pytest.raises(ValueError, match="names"):
        cache.compile_elsewhere(["nowhere.kernel"])
    with pytest.raises(ValueError, match="not a kernel"):
        cache.compile_elsewhere(["loop.CHUNK"])


def test_compile_elsewhere_keeps_to_one_process_on_a_busy_machine(monkeypatch):
    """By default (``auto``) nothing is handed over when no CPU is free: the two processes would
    share one core, and the second's imports and typing make the whole slower."""
    monkeypatch.delenv("AMGC_COMPILE_ELSEWHERE", raising=False)
    monkeypatch.setattr(os, "getloadavg", lambda: (float(os.cpu_count() or 1), 0.0, 0.0))
    assert cache.idle_cpu() is False
    assert cache.compile_elsewhere(["loop.run_ticks"]) == []
    monkeypatch.setattr(os, "getloadavg", lambda: (0.0, 0.0, 0.0))
    assert cache.idle_cpu() is ((os.cpu_count() or 1) >= 2)
    # a caller busy itself counts its own ~1: free below the number of cores
    monkeypatch.setattr(os, "getloadavg", lambda: ((os.cpu_count() or 1) - 0.5, 0.0, 0.0))
    assert cache.idle_cpu() is False
    assert cache.idle_cpu(counting_self=True) is ((os.cpu_count() or 1) >= 2)


# ----------------------------------------------------------------------------- the loop's kernels
@pytest.mark.skipif(not JIT, reason="the JIT is disabled")
def test_the_plant_step_kernel_is_the_plants_own_rk4_and_dynamics_bit_for_bit():
    """``loop.native_plant_step`` (the compiled loop calls it through a function pointer): with
    ``STEP`` it is ``rk4_step_kernel``; with ``WRENCH`` its acceleration is the forward dynamics
    of ``tau - visc dq`` and its joint wrenches the RNEA at that acceleration; with both, the
    RK4 from that first stage is the same step. ``WRENCH_FALLBACK`` (nothing advanced) for a
    non-finite acceleration."""
    from amgc.compiled import loop
    from amgc.compiled.cache import ready
    from amgc.compiled.layout import work_size
    from amgc.model.robots import heavy_duty_4r

    robot = heavy_duty_4r()
    fast = robot.compiled_dynamics()
    n, C = robot.dof, robot.compiled_dynamics().C
    step = ready(loop.native_plant_step)
    rng = np.random.default_rng(3)
    q, dq, tau = rng.normal(size=n), rng.normal(size=n), 1e3 * rng.normal(size=n)
    visc, dt = np.full(n, 0.7), 1e-3
    W = np.zeros(loop.plant_work_size(n))
    # STEP: rk4_step_kernel
    q1, dq1 = q.copy(), dq.copy()
    assert step(C, W, q1, dq1, tau, visc, dt, 2, loop.STEP) == loop.DONE
    q2, dq2 = q.copy(), dq.copy()
    assert fast.rk4_step_kernel(C, np.zeros(work_size(n)), q2, dq2, tau, visc, dt, 2) == 0
    assert np.array_equal(q1, q2) and np.array_equal(dq1, dq2)
    # WRENCH: the acceleration and the joint wrenches, the state left alone
    q3, dq3 = q.copy(), dq.copy()
    assert step(C, W, q3, dq3, tau, visc, dt, 2, loop.WRENCH) == loop.DONE
    assert np.array_equal(q3, q) and np.array_equal(dq3, dq)
    data = robot.create_data()
    ddq = robot.forward_dynamics(q, dq, tau - visc * dq, data)
    robot.inverse_dynamics(q, dq, ddq, data)
    assert np.array_equal(loop.plant_wrench(W, n), data.F)
    # WRENCH | STEP: the same step as STEP alone
    q4, dq4 = q.copy(), dq.copy()
    assert step(C, W, q4, dq4, tau, visc, dt, 2, loop.WRENCH | loop.STEP) == loop.DONE
    assert np.array_equal(q4, q1) and np.array_equal(dq4, dq1)
    # a non-finite acceleration: refused before the step
    q5, dq5 = q.copy(), dq.copy()
    bad = tau.copy()
    bad[1] = np.inf
    assert step(C, W, q5, dq5, bad, visc, dt, 2, loop.WRENCH | loop.STEP) == loop.WRENCH_FALLBACK
    assert np.array_equal(q5, q) and np.array_equal(dq5, dq)


@pytest.mark.skipif(not JIT, reason="the JIT is disabled")
def test_the_path_passes_are_the_per_row_kernels_bit_for_bit():
    """``loop.path_passes`` (tip poses and G(q) of the compiled loop; simulate's tau_ff): the
    rows of ``rnea_batch_kernel`` / ``fk_kernel``; ``SCREEN`` names the first refused row."""
    from amgc.compiled import loop
    from amgc.compiled.cache import ready
    from amgc.model.robots import heavy_duty_4r

    robot = heavy_duty_4r()
    fast = robot.compiled_dynamics()
    rng = np.random.default_rng(4)
    Q, DQ, DDQ = (rng.normal(size=(30, robot.dof)) for _ in range(3))
    passes = ready(loop.path_passes)
    T, tau = np.zeros((30, 4, 4)), np.zeros((30, robot.dof))
    assert passes(fast.C, Q, DQ, DDQ, loop.RATES | loop.TIP | loop.SCREEN, 0, 30, T, tau) == -1
    ref, k = fast.inverse_dynamics_path(Q, DQ, DDQ)
    assert k == -1 and np.array_equal(tau, ref)
    T_ref, _ = fast.tip_jacobians_path(Q)
    assert np.array_equal(T, T_ref)
    G = np.zeros((30, robot.dof))
    assert passes(fast.C, Q, Q, Q, loop.TIP, 10, 20, T, G) == -1  # rates ignored: G(q)
    zero = np.zeros((30, robot.dof))
    G_ref, _ = fast.inverse_dynamics_path(Q, zero, zero)
    assert np.array_equal(G[10:20], G_ref[10:20]) and not G[:10].any() and not G[20:].any()
    DQ[12, 3] = 1e60  # beyond the public dynamics' screen
    assert passes(fast.C, Q, DQ, DDQ, loop.RATES | loop.SCREEN, 0, 30, T, tau) == 12


# ----------------------------------------------------------------------------- helpers
@pytest.mark.skipif(not JIT, reason="compiled path disabled")
def test_every_helper_is_a_helper_dispatcher_without_wrappers():
    from amgc.compiled import core, dynamics, inertia, linalg, mgc, spatial

    from numba.core.registry import CPUDispatcher

    from amgc.compiled import benchmarks, loop

    found = 0
    for module in (core, spatial, linalg, inertia, dynamics, mgc, loop, benchmarks):
        for name, obj in vars(module).items():
            if not isinstance(obj, CPUDispatcher) or obj.py_func.__module__ != module.__name__:
                continue
            if isinstance(obj, core.HelperDispatcher):
                found += 1
                options = obj.targetoptions
                assert options["no_cpython_wrapper"] and options["no_cfunc_wrapper"], name
                assert options["forceinline"], name
            else:  # a kernel, inlined at numba-IR level, or called from Python without a signature
                assert (hasattr(obj, "amgc_signature") or obj.targetoptions.get("inline") == "always"
                        or name == "coriolis_matrix_kernel"), f"{module.__name__}.{name}: not declared by helper()"
    assert found > 100


@pytest.mark.skipif(not JIT, reason="compiled path disabled")
def test_a_helper_called_from_python_goes_through_its_wrapped_twin():
    from numba import njit

    from amgc.compiled.core import HELPER, helper

    @helper(**HELPER)
    def scaled(a, k, offset=1.0):
        s = 0.0
        for i in range(a.shape[0]):
            s += k * a[i]
        return s + offset

    a = np.arange(4.0)
    assert scaled(a, 2.0) == scaled.py_func(a, 2.0) == 13.0  # the default kept
    assert scaled(a, 2.0, 0.5) == 12.5

    @njit
    def caller(a):
        return scaled(a, 3, 0.0) + scaled(a, 4, 0.0)  # literal 3 and 4: one int64 specialisation

    assert caller(a) == 42.0
    int_signatures = [sig for sig in scaled.signatures if "Literal" in str(sig)]
    assert int_signatures == []
    assert len([sig for sig in scaled.signatures if "int64" in str(sig[1])]) == 1


@pytest.mark.skipif(not JIT, reason="compiled path disabled")
def test_a_function_pointer_is_typed_and_addressed_once(monkeypatch):
    import numba
    import numba.experimental.function_type as numba_function_type
    from numba.core.types.function_type import CompileResultWAP
    from numba.core.typing.typeof import Purpose

    from amgc.compiled import cache, loop

    kernel = cache.ready(loop.no_power_flow)
    pointer = loop.function_pointer(kernel)
    plain = CompileResultWAP(kernel.overloads[kernel.signatures[0]])
    assert isinstance(pointer, CompileResultWAP)  # still numba's protocol for first-class functions
    assert pointer.numba_type == numba.typeof(plain, Purpose.argument)
    assert pointer.__wrapper_address__() == plain.__wrapper_address__() != 0

    def no_new_type(*args):
        raise AssertionError("a FunctionType built at dispatch")

    monkeypatch.setattr(numba_function_type, "FunctionType", no_new_type)  # what numba's typeof builds
    with pytest.raises(AssertionError, match="at dispatch"):  # the check can fail: numba's own path
        numba.typeof(plain, Purpose.argument)
    assert numba.typeof(pointer, Purpose.argument) is pointer.numba_type
    monkeypatch.setattr(plain.cres.library, "get_pointer_to_function", no_new_type)
    monkeypatch.setattr(kernel.overloads[kernel.signatures[0]].library, "get_pointer_to_function", no_new_type)
    assert pointer.__wrapper_address__() != 0  # no symbol lookup either
