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

import inspect

from numba import config as _numba_config
from numba import njit, types
from numba.core.extending import intrinsic
from numba.core.registry import CPUDispatcher
from numba.core.types.function_type import CompileResultWAP
from numba.core.typing.typeof import typeof_impl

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

# ----------------------------------------------------------------------------- options
#: Kernels: cached on disk.
KERNEL = dict(cache=True, fastmath=False)
#: Kernels that must not raise on a float division by zero (numpy semantics: inf/nan).
KERNEL_NP = dict(KERNEL, error_model="numpy")
#: Helpers (:func:`helper`): compiled with the kernel that calls them, inlined at the LLVM
#: level. (A call between separately compiled numba functions costs an NRT incref/decref pair
#: per array argument; inlining at numba-IR level, ``inline="always"``, triples the compile time.)
HELPER = dict(fastmath=False, forceinline=True)
HELPER_NP = dict(HELPER, error_model="numpy")


# ----------------------------------------------------------------------------- helpers
class HelperDispatcher(CPUDispatcher):
    """The dispatcher of a helper: a function compiled only as a part of the kernels that call
    it (inlined into them by LLVM), so two things a dispatcher normally builds with every
    specialisation are left out, and a first run compiles ~20 % less (the MGC tick, the plant's
    step and the loop: 25.8 → 20.4 s of CPU; docs/PERFORMANCE.md, "First run"):

    * the Python and C wrappers (numba's ``no_cpython_wrapper``/``no_cfunc_wrapper``): a call
      from Python instead compiles, once, a wrapped twin that calls the helper (:meth:`__call__`;
      tests and inspection do this), so the helper stays callable from Python with the same
      numbers;
    * specialisations on literal arguments: a kernel that calls ``view(W, 0, (n, 4, 4))`` and
      ``view(W, o, (n, 6, 6))`` would compile ``view`` twice (for ``Literal[int](0)`` and
      ``Literal[int](4)`` against ``int64``); the arguments are typed as their non-literal
      types (:meth:`get_call_template`). LLVM still folds the constants after inlining.
    """

    def get_call_template(self, args, kws):
        args = tuple(types.unliteral(a) for a in args)
        kws = {k: types.unliteral(v) for k, v in kws.items()}
        return super().get_call_template(args, kws)

    def __call__(self, *args, **kwargs):
        twin = self.__dict__.get("_python_twin")
        if twin is None:
            twin = self._python_twin = _wrapped_twin(self)
        return twin(*args, **kwargs)


def _wrapped_twin(dispatcher: HelperDispatcher):
    """A numba function with the helper's parameters (and defaults) that returns the helper's
    result, compiled with the Python wrapper the helper goes without."""
    parameters = inspect.signature(dispatcher.py_func).parameters.values()
    plain = inspect.Signature([p.replace(annotation=inspect.Parameter.empty) for p in parameters])
    names = ", ".join(plain.parameters)
    namespace = {"helper": dispatcher}
    exec(f"def twin{plain}:\n    return helper({names})\n", namespace)  # noqa: S102 (names from the helper's own signature)
    options = {k: v for k, v in dispatcher.targetoptions.items()
               if k not in ("nopython", "no_cpython_wrapper", "no_cfunc_wrapper", "forceinline")}
    return njit(**options)(namespace["twin"])


def helper(**options):
    """Decorator of a helper (``options``, default :data:`HELPER`): a :class:`HelperDispatcher`
    compiled when a kernel that calls it compiles, or the plain function under numba's
    ``NUMBA_DISABLE_JIT``."""
    def wrap(py_func):
        if _numba_config.DISABLE_JIT:
            return py_func
        targetoptions = dict(options or HELPER, nopython=True, no_cpython_wrapper=True, no_cfunc_wrapper=True)
        return HelperDispatcher(py_func, targetoptions=targetoptions)
    return wrap



# ----------------------------------------------------------------------------- views
def _view_codegen(context, builder, signature, args):
    from numba.np.arrayobj import make_array, np_cfarray

    W_type, o_type, shape_type = signature.args
    ndim = signature.return_type.ndim
    data = make_array(W_type)(context, builder, args[0]).data
    ptr = builder.gep(data, [context.cast(builder, args[1], o_type, types.intp)])
    dims = [context.cast(builder, builder.extract_value(args[2], k), shape_type[k], types.intp) for k in range(ndim)]
    shape = context.make_tuple(builder, types.UniTuple(types.intp, ndim), dims)
    return np_cfarray(context, builder,
                      signature.return_type(types.CPointer(types.float64), types.UniTuple(types.intp, ndim)),
                      (ptr, shape))


@intrinsic
def view(typingctx, W, o, shape):
    """The C-ordered view of ``shape`` of the C-contiguous float64 array ``W`` from flat offset
    ``o`` (floats), without a reference count or a runtime call (``numba.carray``'s lowering on
    ``W``'s data, expanded in place: ~2 ns). A slice ``W[k]`` or a ``reshape`` increments and
    decrements ``W``'s reference count (two atomic calls, ~12 ns) or calls a runtime helper
    (~20 ns); ``as_strided`` views have numba's layout ``A``, with which the RK4 ran the S1 tick
    ~15 % slower. An intrinsic, not a helper: no function boundary, so a kernel compiled without
    numba's runtime (``_nrt=False``, which refuses a called function returning an array it was not
    given) may make views too. The caller keeps ``W`` alive and within its size."""
    if not (isinstance(W, types.Array) and W.dtype == types.float64 and isinstance(shape, types.BaseTuple)):
        return None
    return types.Array(types.float64, len(shape), "C")(W, o, shape), _view_codegen


@helper(**HELPER_NP)
def row(A, k):
    """Row ``k`` (m,) of the C-ordered float64 matrix ``A`` (N, m) as a :func:`view`."""
    m = A.shape[1]
    return view(A, k * m, (m,))


@helper(**HELPER_NP)
def whole(a):
    """The float64 vector ``a`` as a :func:`view` (the type of :func:`row`'s, so either can be
    passed where the other is)."""
    return view(a, 0, (a.shape[0],))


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


# ----------------------------------------------------------------------------- function pointers
class FunctionPointer(CompileResultWAP):
    """A compiled kernel's one specialisation ``cres`` as a first-class function argument of
    another kernel (the loop's controller tick, power flow and plant step), with its numba type
    and address computed once: numba types such an argument anew on every call
    (``FunctionType(sig)``) and looks its address up in LLVM's symbol table as it unboxes it, and
    the compiled loop calls ``run_ticks`` with three of them every chunk (112 -> 58 µs a call)."""

    def __init__(self, cres):
        super().__init__(cres)
        self.numba_type = types.FunctionType(cres.signature)
        self._address = super().__wrapper_address__()

    def __wrapper_address__(self) -> int:
        return self._address


@typeof_impl.register(FunctionPointer)
def _typeof_function_pointer(val, c):
    return val.numba_type
