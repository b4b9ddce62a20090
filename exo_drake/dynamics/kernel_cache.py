"""Where the compiled kernels live and who compiles them: the state of the
kernels' sources (:func:`source_hash`) and the cache folder it names, the
pruning of old states, one compile lock per compiled function, and which
compiled code a process runs (``$EXO_DRAKE_KERNELS``, :func:`kernel_mode`;
the ahead-of-time module's :func:`aot_path`). Neither numba nor the kernels
are imported here."""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import importlib.machinery
import importlib.metadata
import os
import re
import shutil
import threading
from pathlib import Path

import numpy as np

from exo_drake.dynamics import KernelModeError


_IMPORT = re.compile(rb"^\s*(?:from|import)\s+exo_drake\.([\w.]+)", re.M)
_USES_JIT = re.compile(rb"exo_drake\.dynamics\.jit\b"
                       rb"|from\s+exo_drake\.dynamics\s+import\s+jit\b")
# A module that defines compiled code: a @kernel or @core function, or one
# wrapped by a call of them.
_DEFINES = re.compile(rb"^\s*@(?:kernel|core)\b|\b(?:kernel|core)\(", re.M)


# How the kernels are compiled (numba's options, the ahead-of-time build).
COMPILER_MODULES = ("dynamics/jit.py", "dynamics/jit_numba.py",
                    "dynamics/kernel_types.py", "dynamics/kernel_cache.py",
                    "runs/aot_compile.py")


def kernel_sources(root: Path) -> list[Path]:
    """The modules compiled code can depend on: these (how it is compiled), every module that defines a :func:`kernel` or a :func:`core`
    function with it and, with them, every package module they import,
    transitively (numba freezes
    the globals a kernel reads, constants of other modules included). A
    module that only uses a helper of this one (``config_array`` in the
    LCM status decoder) is not one of them unless a kernel's module
    imports it."""
    files = {f.relative_to(root): f.read_bytes() for f in root.rglob("*.py")}
    todo = [r for r, b in files.items()
            if r.as_posix() in COMPILER_MODULES
            or (_USES_JIT.search(b) and _DEFINES.search(b))]
    seen = set(todo)
    while todo:
        for name in _IMPORT.findall(files[todo.pop()]):
            parts = name.decode().split(".")
            for n in range(len(parts), 0, -1):   # a module or a package
                for rel in (Path(*parts[:n]).with_suffix(".py"),
                            Path(*parts[:n], "__init__.py")):
                    if rel in files and rel not in seen:
                        seen.add(rel)
                        todo.append(rel)
    return [root / r for r in sorted(seen)]


def source_hash(root: Path | None = None) -> str:
    """Hash of the modules of :func:`kernel_sources`: numba's on-disk cache
    keys a kernel only by its own file, so a kernel that inlines a
    :func:`core` function of another file would load stale machine code
    after that file changed. The cache therefore lives in a directory per
    state of those sources (an edit elsewhere, e.g. in the experiments or
    the commands, keeps the compiled kernels)."""
    h = hashlib.sha256()
    root = Path(__file__).resolve().parents[1] if root is None else Path(root)
    for f in kernel_sources(root):
        h.update(str(f.relative_to(root)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


ROOT = Path(__file__).resolve().parents[1]   # the exo_drake package


def toolchain() -> str:
    """The compiler's versions a cached kernel depends on besides its
    sources (numba, its LLVM binding, NumPy's ABI); Python's version is in
    numba's file names. Read from the installed packages' metadata, so a
    process that loads the ahead-of-time kernels does not import numba."""
    return (f"numba-{importlib.metadata.version('numba')}"
            f"_llvmlite-{importlib.metadata.version('llvmlite')}"
            f"_numpy-{np.__version__}")


def cache_dir() -> str:
    """Where this package's kernels are cached: ``$NUMBA_CACHE_DIR`` (or
    ``$XDG_CACHE_HOME``/exo_drake/numba, else ~/.cache/exo_drake/numba) /
    :func:`source_hash` / :func:`toolchain`. Nothing in it depends on where
    the package lies (:class:`ContentCacheLocator`)."""
    base = os.environ.get("NUMBA_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(
            os.path.expanduser("~"), ".cache"), "exo_drake", "numba")
    return os.path.join(base, source_hash(), toolchain())


CACHE_DIR = cache_dir()   # once per process, at import (as numba's own)
KEEP_STATES = 8           # source states whose kernels stay on disk
_STATE_NAME = re.compile(r"^[0-9a-f]{16}$")   # a source_hash() folder


def prune_states(base: str, current: str, keep: int = KEEP_STATES) -> list[str]:
    """Delete the kernels of all but the ``keep`` most recently used source
    states under ``base`` (the folders :func:`source_hash` names; the one
    named ``current`` is always kept): every edit of a kernel's sources
    starts a new state of ~9 MB, and nothing else removes the old ones.
    Last use is the newest modification time of a state's ``compile.lock``
    files (touched whenever a process takes the lock); a state whose lock
    another process holds is kept. Returns the paths deleted."""
    try:
        names = [n for n in os.listdir(base)
                 if _STATE_NAME.match(n) and n != current]
    except OSError:
        return []

    def last_use(name: str) -> float:
        d = os.path.join(base, name)
        stamps = [os.path.getmtime(os.path.join(d, t, "compile.lock"))
                  for t in os.listdir(d)
                  if os.path.exists(os.path.join(d, t, "compile.lock"))]
        return max(stamps, default=os.path.getmtime(d))

    ages = []
    for n in names:
        try:
            ages.append((last_use(n), n))
        except OSError:
            continue
    deleted = []
    for _, name in sorted(ages, reverse=True)[max(keep - 1, 0):]:
        d = os.path.join(base, name)
        held = []
        try:
            for t in os.listdir(d):
                lock = os.path.join(d, t, "compile.lock")
                if not os.path.exists(lock):
                    continue
                fd = os.open(lock, os.O_RDWR)
                held.append(fd)
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:       # in use by another process (or vanished)
            for fd in held:
                os.close(fd)
            continue
        shutil.rmtree(d, ignore_errors=True)
        for fd in held:
            os.close(fd)
        deleted.append(d)
    return deleted


_LOCK = threading.RLock()
_HELD: dict[str, list] = {}     # lock name -> [its fd (or None), depth]
_STATE = {"fd": None, "depth": 0, "pruned": False}


def lock_name(py_func) -> str:
    """The lock of one compiled function's cache entries: what names its
    numba index file (module, qualified name, first line), so a kernel and
    the :func:`core` function it registers (the same Python function, two
    dispatchers, one index) share it."""
    return (f"{py_func.__module__}.{py_func.__qualname__}"
            f"-{py_func.__code__.co_firstlineno}")


def lock_path(name: str) -> str:
    """The file :func:`compile_lock` locks for ``name``."""
    return os.path.join(CACHE_DIR, "locks", name + ".lock")


def _flock(path: str, op: int) -> int | None:
    """An open ``path`` locked with ``op``; None without a writable cache
    folder (then each process compiles on its own)."""
    fd = None
    try:
        os.makedirs(os.path.dirname(path), exist_ok=True)
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        fcntl.flock(fd, op)
        return fd
    except OSError:
        if fd is not None:
            os.close(fd)
        return None


def _unlock(fd: int | None) -> None:
    if fd is not None:
        fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)


def _enter_state() -> None:
    """A shared lock on the source state's ``compile.lock`` while any
    function's lock is held, touching it (its last use): :func:`prune_states`
    leaves a state in use alone. The first time in a process the old states
    are pruned."""
    if _STATE["depth"] == 0:
        fd = _flock(os.path.join(CACHE_DIR, "compile.lock"), fcntl.LOCK_SH)
        if fd is not None:
            try:
                os.utime(fd)
                if not _STATE["pruned"]:
                    _STATE["pruned"] = True
                    state = os.path.dirname(CACHE_DIR)
                    prune_states(os.path.dirname(state),
                                 os.path.basename(state))
            except OSError:
                pass
        _STATE["fd"] = fd
    _STATE["depth"] += 1


def _leave_state() -> None:
    _STATE["depth"] -= 1
    if _STATE["depth"] == 0:
        _unlock(_STATE["fd"])
        _STATE["fd"] = None


@contextlib.contextmanager
def compile_lock(name: str):
    """Held while one function's cache entries (:func:`lock_name`) are
    compiled or loaded: an exclusive ``flock`` on :func:`lock_path`, so two
    processes that need the same kernel at once (the workers of an
    experiment starting their first trials) do not both compile it, nor
    write its index at once: the second waits, then loads the first's from
    the cache. Different functions compile at the same time in different
    processes (two test workers, or two experiment workers on different
    conditions). A kernel's lock is held while numba compiles the
    non-inlined :func:`core` functions it calls, each under its own lock:
    locks are taken in call order, so without recursion between functions
    no two processes wait on each other. Re-entrant within a process (one
    thread compiles at a time, as numba's own compiler lock has it);
    without a writable cache folder, no lock."""
    with _LOCK:
        held = _HELD.get(name)
        if held is None:
            _enter_state()
            held = _HELD[name] = [_flock(lock_path(name), fcntl.LOCK_EX), 0]
        held[1] += 1
        try:
            yield
        finally:
            held[1] -= 1
            if held[1] == 0:
                del _HELD[name]
                _unlock(held[0])
                _leave_state()


# -- which compiled code a process runs -------------------------------------
KERNELS_ENV = "EXO_DRAKE_KERNELS"
MODES = ("auto", "jit", "aot")
AOT_MODULE = "exo_drake_kernels"


def aot_path() -> str:
    """The ahead-of-time module of this state of the sources
    (:mod:`exo_drake.dynamics.aot` builds it): in :data:`CACHE_DIR`, so it
    follows the sources and the compiler's versions like numba's cache, and
    old states are pruned with it."""
    return os.path.join(CACHE_DIR, "aot",
                        AOT_MODULE + importlib.machinery.EXTENSION_SUFFIXES[0])


def aot_name(name: str) -> str:
    """The exported name of the kernel :func:`lock_name` ``name`` in the
    ahead-of-time module (short: numba's ahead-of-time compiler failed to
    type an inlined function under some long export names)."""
    return "k" + hashlib.sha256(name.encode()).hexdigest()[:16]


def kernel_mode(value: str | None = None) -> str:
    """``jit`` or ``aot`` for ``$EXO_DRAKE_KERNELS`` (``value``): ``auto``
    is ``aot`` when this state's module has been built."""
    mode = (os.environ.get(KERNELS_ENV, "") if value is None else value) \
        or "auto"
    if mode not in MODES:
        raise KernelModeError(f"{KERNELS_ENV}={mode!r}: must be one of "
                              f"{', '.join(MODES)}")
    built = os.path.exists(aot_path())
    if mode == "aot" and not built:
        raise KernelModeError(
            f"{KERNELS_ENV}=aot: no ahead-of-time kernels for this state of "
            f"the sources ({aot_path()}); build them with "
            "`exo-drake kernels build`")
    return "aot" if mode == "aot" or (mode == "auto" and built) else "jit"


def touch_state() -> None:
    """Mark this state of the sources as used (its ``compile.lock``'s time,
    :func:`prune_states`), as loading the ahead-of-time module does."""
    _enter_state()
    _leave_state()
