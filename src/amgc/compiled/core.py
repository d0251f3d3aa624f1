"""What every kernel module shares: numba types of the signatures, compile options, status
codes, and whether the compiled path is on.

Kernels (the entry points called from Python or through a function pointer) carry explicit
signatures (C-contiguous float64 arrays; joint-state inputs may be read-only) and
``cache=True``; an argument of another type raises ``TypeError`` at dispatch instead of
silently compiling a new specialisation. Helpers carry no signature and no cache: they are
compiled only while a kernel that calls them compiles, and inlined into it at the LLVM level
(``forceinline``), so a kernel loaded from the disk cache needs none of them.
"""

from __future__ import annotations

from numba import config as _numba_config
from numba import njit, types

from amgc.compiled import jit_disabled_by_environment

#: Whether the compiled path is used (``False`` under ``AMGC_DISABLE_JIT`` or numba's
#: ``NUMBA_DISABLE_JIT``; under the latter the kernels run as plain Python, for debugging).
JIT_ENABLED = not (jit_disabled_by_environment() or bool(_numba_config.DISABLE_JIT))

# ----------------------------------------------------------------------------- status codes
# (defined in the numba-free :mod:`amgc.compiled.status`, so the model can test a kernel's status)
from amgc.compiled.status import (  # noqa: E402,F401  (re-exported)
    ADAPT_FALLBACK,
    BAD_SHAPE,
    NON_FINITE,
    NOT_POSITIVE_DEFINITE,
    OK,
    OUT_OF_RANGE,
)

# ----------------------------------------------------------------------------- types
f8 = types.float64
i8 = types.int64
b1 = types.boolean
vec = types.Array(f8, 1, "C")                    # mutable 1-D
mat = types.Array(f8, 2, "C")                    # mutable 2-D
ten = types.Array(f8, 3, "C")                    # mutable 3-D
vin = types.Array(f8, 1, "C", readonly=True)     # joint-state inputs (may be read-only)
min_ = types.Array(f8, 2, "C", readonly=True)
ivec = types.Array(i8, 1, "C")
T3 = types.UniTuple(f8, 3)
T6 = types.UniTuple(f8, 6)

#: The signature every compiled controller tick shares:
#: ``(constants P, state S, q, dq, q_d, dq_d, ddq_d) -> status``.
TICK = i8(mat, vec, vin, vin, vin, vin, vin)
#: The power-flow kernel of a controller: ``(state S, plant wrenches F (n, 6)) -> status``.
POWER = i8(vec, min_)
#: The signature every compiled plant step shares (:class:`amgc.sim.plants.CompiledPlant`):
#: ``(constants C, work buffer W, q, dq (advanced in place), tau, viscous, dt, substeps, flags)
#: -> status``; :mod:`amgc.compiled.loop` names the flags and statuses.
PLANT = i8(mat, vec, vec, vec, vin, vin, f8, i8, i8)

# ----------------------------------------------------------------------------- options
#: Kernels: cached on disk.
KERNEL = dict(cache=True, fastmath=False)
#: Kernels that must not raise on a float division by zero (numpy semantics: inf/nan).
KERNEL_NP = dict(KERNEL, error_model="numpy")
#: Helpers: compiled with the kernel that calls them, inlined at the LLVM level. (A call
#: between separately compiled numba functions costs an NRT incref/decref pair per array
#: argument; inlining at numba-IR level, ``inline="always"``, triples the compile time.)
HELPER = dict(fastmath=False, forceinline=True)
HELPER_NP = dict(HELPER, error_model="numpy")



def kernel(signature, **options):
    """Decorator of a kernel: a numba dispatcher (``options``, default :data:`KERNEL`) with the
    declared ``signature``, compiled (or loaded from the disk cache) on first use by
    :func:`amgc.compiled.cache.ready`, which then disables further specialisation (the
    dispatcher is the type check). Importing a kernel module so compiles nothing: a command
    pays only for the kernels it calls."""
    def wrap(py_func):
        dispatcher = njit(**(options or KERNEL))(py_func)
        dispatcher.amgc_signature = signature
        return dispatcher
    return wrap


# Before any kernel module (they all import this one) loads kernels from the disk cache: drop
# them if they were compiled from other sources of this package (amgc.compiled.cache).
from amgc.compiled import cache  # noqa: E402

cache.ensure_fresh()
