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

:func:`compile_elsewhere` hands kernels to a second process that compiles them into the same
disk cache while this one compiles others (numba compiles one function at a time per
process, holding the GIL; the machine's second core is otherwise idle on a first run):
``ready`` of a handed-over kernel then waits for it and loads it from the cache. The numbers
are the same either way (the same source, the same compile options, loaded from the same
cache file).
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

#: The kernel modules of the package, in dependency order.
KERNEL_MODULES = ("dynamics", "mgc", "benchmarks", "loop")
STAMP = "amgc-compiled.fingerprint"
_PACKAGE = Path(__file__).resolve().parent
_state = {"checked": None, "where": ""}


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
    finds no writable place: then nothing is cached). Looked up once per package and numba
    cache setting (numba's locators create the directory and test-write a file in it: ~5 ms,
    and every :func:`ready` asks)."""
    from numba import config

    return _cache_dir(str(_PACKAGE if package is None else Path(package)), str(config.CACHE_DIR))


@functools.lru_cache(maxsize=None)
def _cache_dir(package: str, numba_cache_dir: str) -> Path | None:
    from numba.core import caching

    source = str(Path(package) / "core.py")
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


def kernel_name(dispatcher) -> str:
    """``"module.kernel"`` of a kernel dispatcher (e.g. ``"loop.run_ticks"``), as the messages
    and :func:`compile_elsewhere` name it."""
    return f"{dispatcher.py_func.__module__.rsplit('.', 1)[-1]}.{dispatcher.py_func.__qualname__}"


def is_cached(name: str) -> bool:
    """Whether numba's disk cache holds an index for the kernel ``name`` (``"module.kernel"``)."""
    directory = cache_dir()
    return directory is not None and any(directory.glob(f"{name}-*.nbi"))


def ready(dispatcher):
    """``dispatcher`` with its declared signature compiled (from the disk cache when there;
    else compiled, announced on stderr) and further compilation disabled; returned as is
    when it is plain Python (``NUMBA_DISABLE_JIT``) or has no declared signature. A kernel
    handed to a second process by :func:`compile_elsewhere` is waited for and loaded from the
    cache (compiled here if that process failed)."""
    signature = getattr(dispatcher, "amgc_signature", None)
    if signature is None or not hasattr(dispatcher, "disable_compile"):
        return dispatcher
    if getattr(dispatcher, "amgc_ready", False):
        return dispatcher
    with _LOCK:
        if getattr(dispatcher, "amgc_ready", False):
            return dispatcher
        name = kernel_name(dispatcher)
        cold = not is_cached(name)
        job = _ELSEWHERE.get(name)
        t0 = time.perf_counter()
        if cold and job is not None and job.wait(name):
            cold = False
            print(f"amgc: {name} ready after {time.perf_counter() - t0:.1f} s of waiting (compiled in a second"
                  " process)", file=sys.stderr, flush=True)
        if cold:
            print(f"amgc: compiling kernels (once): {name}{_state['where']} ...", file=sys.stderr, flush=True)
        dispatcher.compile(signature)
        dispatcher.disable_compile()
        dispatcher.amgc_ready = True
        if cold:
            print(f"amgc: compiled {name} in {time.perf_counter() - t0:.1f} s{_state['where']} (cached for next"
                  " time)", file=sys.stderr, flush=True)
    return dispatcher


_LOCK = threading.Lock()

# ----------------------------------------------------------------------------- a second process
#: ``0`` (or ``false``, ``no``, ``off``): compile everything in the calling process; ``1``: hand
#: kernels to a second process whatever the load; unset or ``auto``: when a CPU is free.
SECOND_PROCESS_ENV = "AMGC_COMPILE_ELSEWHERE"
#: A kernel handed to a second process -> the job compiling it (one job per call).
_ELSEWHERE: dict[str, _Job] = {}


class _Job:
    """A second Python process compiling kernels into the disk cache; it reports each kernel
    on its stdout (``ok NAME`` / ``failed NAME``) as it finishes, its compile messages go to
    the shared stderr."""

    def __init__(self, names: list[str]):
        import amgc

        self.done: dict[str, bool] = {}
        self._cond = threading.Condition()
        env = dict(os.environ)
        root = str(Path(amgc.__file__).resolve().parents[1])  # the same amgc in the child
        env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
        self.proc = subprocess.Popen(
            [sys.executable, "-c", "import sys; from amgc.compiled import cache; cache._compile_main(sys.argv[1:])",
             *names], stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, env=env, text=True)
        self.names = list(names)
        threading.Thread(target=self._read, name="amgc-compile-elsewhere", daemon=True).start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            status, _, name = line.strip().partition(" ")
            with self._cond:
                self.done[name] = status == "ok"
                self._cond.notify_all()
        self.proc.wait()
        with self._cond:
            for name in self.names:
                self.done.setdefault(name, False)
            self._cond.notify_all()

    def wait(self, name: str) -> bool:
        """Block until the second process has finished ``name``; ``True`` if it compiled it
        into the cache. Says on stderr every 10 s that it is still waiting."""
        t0 = time.perf_counter()
        with self._cond:
            while name not in self.done:
                if not self._cond.wait(timeout=10.0):
                    print(f"amgc: still compiling {name} in a second process"
                          f" ({time.perf_counter() - t0:.0f} s) ...", file=sys.stderr, flush=True)
            return self.done[name]


def idle_cpu(counting_self: bool = False) -> bool:
    """Whether a CPU is free for a second process or thread: more than one, and the 1-minute
    load average below ``cpus - 1`` (on a loaded machine the two processes would share one core,
    and the second's own imports and typing of the shared helpers make the whole slower than
    one); ``counting_self``: the caller has been busy itself (its own ~1 counted in the load
    average), so below ``cpus``."""
    cpus = os.cpu_count() or 1
    try:
        load = os.getloadavg()[0]
    except (OSError, AttributeError):
        load = 0.0
    return cpus >= 2 and load < cpus - (0 if counting_self else 1)


def compile_elsewhere(names) -> list[str]:
    """Start a second process compiling the kernels ``names`` (``"module.kernel"``, e.g.
    ``"loop.run_ticks"``) into numba's disk cache, in order, and return immediately; returns
    the names handed over: those not yet cached nor compiled or handed over here. Nothing is
    handed over (``[]``) when the JIT is off, nothing is cached (no writable cache directory),
    ``AMGC_COMPILE_ELSEWHERE=0``, or, by default (``auto``), when no CPU is free (one CPU, or a
    load average of ``cpus - 1`` or more); ``AMGC_COMPILE_ELSEWHERE=1`` hands over regardless
    of the load. :func:`ready` of a handed-over
    kernel waits for it; a kernel nobody waits for is still cached for the next command
    (the second process finishes its list even if this one has exited)."""
    from amgc.compiled import _FALSY, jit_disabled_by_environment

    names = [str(name) for name in names]
    for name in names:
        module, _, fn = name.partition(".")
        if module not in KERNEL_MODULES or not fn:
            raise ValueError(f"names: expected 'module.kernel' with module one of {KERNEL_MODULES}, got {name!r}")
    setting = os.environ.get(SECOND_PROCESS_ENV, "auto").strip().lower()
    if jit_disabled_by_environment() or setting in _FALSY or (setting == "auto" and not idle_cpu()):
        return []
    from amgc.compiled.core import JIT_ENABLED

    if not JIT_ENABLED or cache_dir() is None:
        return []
    ensure_fresh()  # the stamp is written before the second process looks at it
    todo = []
    for name in names:
        module, _, fn = name.partition(".")
        dispatcher = getattr(import_kernels(module), fn, None)
        if getattr(dispatcher, "amgc_signature", None) is None:
            raise ValueError(f"names: {name!r} is not a kernel of amgc.compiled.{module}")
        if not (getattr(dispatcher, "amgc_ready", False) or name in _ELSEWHERE or is_cached(name)):
            todo.append(name)
    if todo:
        job = _Job(todo)
        for name in todo:
            _ELSEWHERE[name] = job
    return todo


def _compile_main(names: list[str]) -> None:
    """The second process of :func:`compile_elsewhere`: compile ``names`` in order, reporting
    each on stdout (a parent that has exited is ignored: the kernels are cached anyway)."""
    _state["where"] = " in a second process"
    for name in names:
        module, _, fn = name.partition(".")
        try:
            ready(getattr(import_kernels(module), fn))
            status = "ok"
        except Exception as exc:  # noqa: BLE001 -- the parent then compiles it itself
            print(f"amgc: {name} failed to compile in a second process: {exc}", file=sys.stderr, flush=True)
            status = "failed"
        try:
            print(f"{status} {name}", flush=True)
        except OSError:
            pass
