"""One fingerprint over the compiled layer, and the disk cache kept consistent with it.

Numba keys each cached kernel on the modification stamp of the file that defines it, but a
kernel here inlines helpers from the other files of the package and bakes in constants from
:mod:`amgc.lie` (numba#1833): editing ``spatial.py`` would leave ``mgc.py``'s cached kernels
stale. So the whole package has ONE fingerprint, :func:`fingerprint` (SHA-256 of every
source file of the package and of the imported constants' values). :func:`ensure_fresh`
compares it with the stamp file written next to the cache (``amgc-compiled.fingerprint`` in
numba's cache directory of the package) and, when they differ, deletes every cached kernel
of the package (``*.nbi``, ``*.nbc``) before any kernel module is imported, so the kernels
compile again and are cached under the new stamp.

:func:`ready` compiles one kernel (declared with :func:`amgc.compiled.core.kernel`) when it
is first needed, or loads it from the cache, with a message on stderr when it compiles
(``amgc: compiling kernels (once): mgc.mgc_step_kernel ...``) and the seconds it took; a
command compiles only the kernels it calls. :func:`import_kernels` imports a kernel module
(which compiles nothing by itself).
"""

from __future__ import annotations

import hashlib
import importlib
import sys
import threading
import time
from pathlib import Path

#: The kernel modules of the package, in dependency order.
KERNEL_MODULES = ("dynamics", "mgc", "benchmarks", "loop")
STAMP = "amgc-compiled.fingerprint"
_PACKAGE = Path(__file__).resolve().parent
_state = {"checked": None}


def _constants() -> tuple:
    """The constants the kernels import from :mod:`amgc.lie` and :mod:`amgc._validation` (baked
    in when they compile)."""
    from amgc import _validation
    from amgc.lie import inertia_bounds, pseudo_inertia, se3, so3

    return (so3.SMALL_ANGLE, so3.NEAR_PI, se3.Q_SERIES_ANGLE, se3.Q_SERIES_COEFFS,
            pseudo_inertia.EXP_LIMIT, pseudo_inertia.SERIES_CUTOFF, inertia_bounds.INSIDE_RTOL,
            _validation.MAX_JOINT_STATE, _validation.MAX_JOINT_EFFORT)


def fingerprint(package: Path | None = None, constants: tuple | None = None) -> str:
    """SHA-256 (hex) of the package's sources (every ``*.py`` under ``package``, default this
    package, in sorted order, with their relative paths) and of ``constants`` (default the
    values imported from :mod:`amgc.lie`)."""
    package = _PACKAGE if package is None else Path(package)
    h = hashlib.sha256()
    for f in sorted(package.rglob("*.py")):
        h.update(str(f.relative_to(package)).encode())
        h.update(b"\0")
        h.update(f.read_bytes())
    h.update(repr(_constants() if constants is None else constants).encode())
    return h.hexdigest()


def cache_dir(package: Path | None = None) -> Path | None:
    """Numba's cache directory for the kernels defined in ``package`` (``None`` if numba
    finds no writable place: then nothing is cached)."""
    from numba.core import caching

    source = str((_PACKAGE if package is None else Path(package)) / "core.py")
    for cls in caching.CacheImpl._locator_classes:
        try:
            locator = cls.from_function(_probe, source)
            if locator is None:
                continue
            locator.ensure_cache_path()
            return Path(locator.get_cache_path())
        except (OSError, AttributeError, TypeError, ValueError):
            continue
    return None


def _probe():  # a function for numba's cache locators (they look at its code object)
    return None


def invalidate_if_stale(directory: Path, current: str) -> bool:
    """Delete the cached kernels (``*.nbi``, ``*.nbc``) in ``directory`` unless its stamp
    file holds ``current``, then write ``current`` into it. ``True`` if the cache was stale
    (or absent)."""
    directory = Path(directory)
    stamp = directory / STAMP
    try:
        if stamp.read_text().strip() == current:
            return False
    except OSError:
        pass
    for pattern in ("*.nbi", "*.nbc"):
        for f in directory.glob(pattern):
            try:
                f.unlink()
            except OSError:
                pass
    try:
        directory.mkdir(parents=True, exist_ok=True)
        stamp.write_text(current + "\n")
    except OSError:
        pass
    return True


def ensure_fresh() -> bool:
    """Once per process, before the first kernel module is imported: drop the package's
    cached kernels if they were compiled from other sources. ``True`` if they were dropped."""
    if _state["checked"] is None:
        directory = cache_dir()
        _state["checked"] = bool(directory is not None and invalidate_if_stale(directory, fingerprint()))
    return _state["checked"]


def import_kernels(name: str):
    """Import ``amgc.compiled.<name>`` (one of :data:`KERNEL_MODULES`) after the freshness
    check; its kernels compile on first use (:func:`ready`)."""
    if name not in KERNEL_MODULES:
        raise ValueError(f"name: expected one of {KERNEL_MODULES}, got {name!r}")
    ensure_fresh()
    return importlib.import_module(f"amgc.compiled.{name}")


def ready(dispatcher):
    """``dispatcher`` with its declared signature compiled (from the disk cache when there;
    else compiled, announced on stderr) and further compilation disabled; returned as is
    when it is plain Python (``NUMBA_DISABLE_JIT``) or has no declared signature."""
    signature = getattr(dispatcher, "amgc_signature", None)
    if signature is None or not hasattr(dispatcher, "disable_compile"):
        return dispatcher
    if getattr(dispatcher, "amgc_ready", False):
        return dispatcher
    with _LOCK:
        if getattr(dispatcher, "amgc_ready", False):
            return dispatcher
        module = dispatcher.py_func.__module__.rsplit(".", 1)[-1]
        name = f"{module}.{dispatcher.py_func.__qualname__}"
        directory = cache_dir()
        cold = directory is None or not any(directory.glob(f"{name}-*.nbi"))
        if cold:
            print(f"amgc: compiling kernels (once): {name} ...", file=sys.stderr, flush=True)
        t0 = time.perf_counter()
        dispatcher.compile(signature)
        dispatcher.disable_compile()
        dispatcher.amgc_ready = True
        if cold:
            print(f"amgc: compiled {name} in {time.perf_counter() - t0:.1f} s (cached for next time)",
                  file=sys.stderr, flush=True)
    return dispatcher


_LOCK = threading.Lock()
