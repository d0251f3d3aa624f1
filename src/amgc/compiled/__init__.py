"""The compiled layer: every numba kernel of amgc, each algorithm written once.

The numpy code elsewhere in the package (``Robot.*_reference``, the controllers'
``step_reference``, :mod:`amgc.lie`) is the readable statement of the paper and the oracle of
the tests; this package is its single-source compiled twin. Modules, from the bottom up:

=========================  ===========================================================
:mod:`.core`               numba types, compile options, status codes, :data:`JIT_ENABLED`
:mod:`.layout`             the packed robot constants ``C`` (:data:`ROBOT_COLUMNS`), as a
                           named public description, and :func:`~.layout.pack_constants`
:mod:`.spatial`            scalar spatial algebra: cross products, Lie bracket,
                           ``Ad_{T^{-1}}`` and its transpose on vectors, the closed-form
                           screw exponential (eq. ``Ti``), SO(3)/SE(3) logarithm pieces
:mod:`.linalg`             small linear algebra: Cholesky factor/solve, symmetric 4x4
                           register algebra, ``f^{-1}(L) -> M``
:mod:`.dynamics`           robot passes (kinematics, RNEA, CRBA, forward dynamics, RK4) and
                           their kernels (used by :class:`amgc.dynamics.fast.FastDynamics`)
:mod:`.mgc`                the MGC / AMGC tick (one function per module law)
:mod:`.benchmarks`         CTC, VDC, GIC, Slotine-Li, Lee-Kwon-Park ticks
:mod:`.loop`               the compiled closed loop (used by :mod:`amgc.sim.fast_loop`)
:mod:`.cache`              one fingerprint over this package; stale disk caches are dropped
=========================  ===========================================================

Kernels are compiled on first use of their module (explicit signatures: the dispatcher is
the type check) and cached on disk by numba (``cache=True``). Numba keys a cache entry on its
own source file only, while kernels inline helpers from the other files here: importing this
package compares :func:`amgc.compiled.cache.fingerprint` (all of the package's sources plus
the constants it imports from :mod:`amgc.lie`) with the stamp next to the cache and drops
every cached kernel of the package when they differ.

Importing this package does not import numba; :func:`load` imports a kernel module, telling
the user on stderr when it compiles (``amgc: compiling kernels (once): ...``).
``AMGC_DISABLE_JIT=1`` keeps numba out entirely (the reference path runs everywhere).
"""

from __future__ import annotations

import os

_FALSY = ("", "0", "false", "no", "off")


def jit_disabled_by_environment() -> bool:
    """``True`` when ``AMGC_DISABLE_JIT`` is set to a true value (anything but empty, ``0``,
    ``false``, ``no``, ``off``): the compiled layer is then never imported."""
    return os.environ.get("AMGC_DISABLE_JIT", "").strip().lower() not in _FALSY


def load(name: str):
    """The kernel module ``amgc.compiled.<name>`` (``"dynamics"``, ``"mgc"``, ``"benchmarks"``,
    ``"loop"``), imported on first call; a cold cache is announced on stderr with the time it
    took. Returns ``None`` when the JIT is disabled (``AMGC_DISABLE_JIT`` or numba's
    ``NUMBA_DISABLE_JIT``)."""
    if jit_disabled_by_environment():
        return None
    from amgc.compiled import cache

    module = cache.import_kernels(name)
    return module if module.JIT_ENABLED else None


def binding_covers(obj, binder: str, names) -> bool:
    """Whether the class of ``obj`` that defines the binding method ``binder`` (e.g.
    ``"compiled_tick"``) is also the most derived class defining each method in ``names``: a
    subclass that changes one of them below the binding (and so the law the kernel computes)
    is not covered, and runs its Python path."""
    mro = type(obj).__mro__

    def owner(name):
        return next((i for i, k in enumerate(mro) if name in k.__dict__), len(mro))

    bound = owner(binder)
    return bound < len(mro) and all(owner(name) >= bound for name in names)
