"""Compiled numeric kernels (numba) for the per-tick hot paths.

Explicit signatures, compiled at the first call and cached on disk; the
systems call them once at construction, so a control loop never waits for a
compilation. Inputs are read-only arrays of any layout (``R1``, ``R2``),
outputs fresh C-contiguous arrays (``C1``..``C3``); a block's configuration
is a ``NamedTuple`` typed by :func:`record` (one native struct). Each kernel
is tested against the NumPy expression or the Drake model; what a call
costs: docs/history.md.
"""

from __future__ import annotations

import contextlib
import fcntl
import functools
import hashlib
import math
import os
import re
import shutil
import threading
from pathlib import Path

import llvmlite
import numba
import numpy as np
from numba import njit, types
from numba.core import sigutils
from numba.core.caching import CacheImpl, _CacheLocator

F8 = types.float64
B1 = types.boolean
I8 = types.int64
R1 = types.Array(F8, 1, "A", readonly=True)
R2 = types.Array(F8, 2, "A", readonly=True)
I1 = types.Array(types.int64, 1, "A", readonly=True)
C1 = types.Array(F8, 1, "C")
C2 = types.Array(F8, 2, "C")
C3 = types.Array(F8, 3, "C")
Tuple = types.Tuple
__all__ = ["B1", "C1", "C2", "C3", "F8", "I1", "I8", "R1", "R2", "Tuple",
           "UniTuple", "all_finite", "config_array", "core", "kernel", "record",
           "sumsq", "types"]
UniTuple = types.UniTuple


_IMPORT = re.compile(rb"^\s*(?:from|import)\s+exo_drake\.([\w.]+)", re.M)
_USES_JIT = re.compile(rb"exo_drake\.dynamics\.jit\b"
                       rb"|from\s+exo_drake\.dynamics\s+import\s+jit\b")
# A module that defines compiled code: a @kernel or @core function, or one
# wrapped by a call of them.
_DEFINES = re.compile(rb"^\s*@(?:kernel|core)\b|\b(?:kernel|core)\(", re.M)


def kernel_sources(root: Path) -> list[Path]:
    """The modules compiled code can depend on: this one, every module that
    defines a :func:`kernel` or a :func:`core` function with it and, with
    them, every package module they import, transitively (numba freezes
    the globals a kernel reads, constants of other modules included). A
    module that only uses a helper of this one (``config_array`` in the
    LCM status decoder) is not one of them unless a kernel's module
    imports it."""
    files = {f.relative_to(root): f.read_bytes() for f in root.rglob("*.py")}
    todo = [r for r, b in files.items()
            if r.as_posix() == "dynamics/jit.py"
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
    numba's file names."""
    return (f"numba-{numba.__version__}_llvmlite-{llvmlite.__version__}"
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


@functools.lru_cache(maxsize=None)
def _file_hash(path: str) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


class ContentCacheLocator(_CacheLocator):
    """numba's on-disk cache locator for the kernels of this package, keyed
    by content alone. numba's own locators put a module's cache in a folder
    named by a hash of the module's absolute directory (and older numba
    versions checked it by the file's modification time), so every checkout
    of the same sources -- a fresh clone, a worktree, a copy a Dask worker
    imports -- compiled every kernel again (about 1 min per process,
    docs/performance.md). Here the folder is ``CACHE_DIR`` (the hash of
    every module compiled code can depend on, and the compiler's versions)
    plus the module's path inside the package; the index is stamped with a
    hash of the module's bytes; entries are keyed by numba as before (the
    function's name and first line, its bytecode, the signature, the
    target CPU). Registered first in numba's list of locators when this
    module is imported; it claims only files inside the package."""

    def __init__(self, py_func, py_file: str, rel: Path):
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno
        self._cache_path = os.path.join(CACHE_DIR, *rel.parent.parts)

    def get_cache_path(self) -> str:
        return self._cache_path

    def get_source_stamp(self) -> str:
        return _file_hash(self._py_file)

    def get_disambiguator(self) -> str:
        return str(self._lineno)

    @classmethod
    def from_function(cls, py_func, py_file):
        try:
            rel = Path(py_file).resolve().relative_to(ROOT)
        except (OSError, ValueError):
            return None                   # not this package's: numba's own
        self = cls(py_func, py_file, rel)
        try:
            self.ensure_cache_path()
        except OSError:
            return None                   # not writable: numba's own
        return self


if ContentCacheLocator not in CacheImpl._locator_classes:
    CacheImpl._locator_classes.insert(0, ContentCacheLocator)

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


def _converter(t):
    """How a Python caller's argument becomes numba type ``t``: arrays of
    the dtype (lists, ints, writable or read-only arrays), floats, ints,
    booleans; anything else (a configuration struct) as it is."""
    if isinstance(t, types.Array):
        dtype = np.dtype(str(t.dtype))
        return lambda x: x if (isinstance(x, np.ndarray) and x.dtype == dtype) \
            else np.asarray(x, dtype=dtype)
    if isinstance(t, types.Boolean):
        return bool
    if isinstance(t, types.Integer):
        return int
    if isinstance(t, types.Float):
        return float
    return None


def release_linking_module(cres) -> None:
    """Free the LLVM module numba keeps beside a compiled function's machine
    code so that other compiled code can link (inline) it: the library's
    bitcode, parsed back into LLVM IR when the function is loaded from the
    cache (``CodeLibrary._shared_module``). For the 11 kernels of a default
    trial that IR is 13 MB of resident memory (1.5 MB of bitcode, 1.1 MB of
    it the fused WECC tick's two kernels; docs/performance.md, "A trial's
    peak memory: the log and the analysis"). Only for a :func:`kernel`: a
    dispatcher of its own, called from Python alone (compiled code calls
    the :func:`core` function, a different dispatcher) and closed to
    compilation after its one signature, so nothing links against it
    again; its machine code and entry point stay as they are."""
    lib = cres.library
    if getattr(lib, "_shared_module", None) is not None:
        lib._shared_module = None


def kernel(signature):
    """A kernel called from Python: ``numba.njit`` (on-disk cache, no GIL)
    compiled for exactly ``signature`` at its first call -- not at import,
    so a process compiles (or loads from numba's cache) only the kernels it
    uses -- and never for other argument types: a Python caller's arguments
    are converted to the signature's (:func:`_converter`). Decorates a
    function, or registers a :func:`core` function in one line
    (``torque_limit = kernel(C1(R1, F8, F8))(torque_limit_core)``: the
    kernel is the core function itself, compiled for ``signature``)."""
    def decorate(func):
        py = getattr(func, "py_func", func)      # a core function's Python
        disp = njit(cache=True, nogil=True)(py)
        state = {"ready": False}
        convert = [_converter(t) for t in signature.args]
        name = lock_name(py)

        def ready():
            if not state["ready"]:
                with compile_lock(name):
                    disp.compile(signature)
                disp.disable_compile()
                release_linking_module(disp.overloads[signature.args])
                state["ready"] = True

        @functools.wraps(py)
        def call(*args):
            ready()
            return disp(*(c(a) if c is not None else a
                          for c, a in zip(convert, args)))

        def entry():
            """The compiled function without numba's type dispatch (about
            0.5 µs per call instead of 1-10 µs with configuration structs):
            for per-tick callers that pass exactly the signature's types
            (float64 arrays of the declared dimensions; nothing is
            checked)."""
            ready()
            return disp.overloads[signature.args].entry_point

        call.dispatcher = disp
        call.entry = entry
        return call
    return decorate


_SCALARS = {"float": F8, "bool": B1, "int": I8}


def record(cls, **fields):
    """The numba type of the ``typing.NamedTuple`` class ``cls``. Fields
    annotated ``float`` / ``bool`` / ``int`` are float64 / boolean / int64;
    the others are given in ``fields``: an int = a float array of that
    dimension, or a numba type (e.g. the :func:`record` of a nested
    configuration). Arrays are C-contiguous: make them with
    :func:`config_array` (numba does not convert the members of a
    struct)."""
    out = []
    for name, ann in cls.__annotations__.items():
        if name in fields:
            f = fields[name]
            out.append(types.Array(F8, f, "C") if isinstance(f, int) else f)
            continue
        key = (ann if isinstance(ann, str)
               else getattr(ann, "__forward_arg__", None)
               or getattr(ann, "__name__", ""))
        if key not in _SCALARS:
            raise TypeError(f"{cls.__name__}.{name}: annotate float, bool "
                            "or int, or give its type in fields")
        out.append(_SCALARS[key])
    if all(t == out[0] for t in out):  # as numba.typeof types it
        return types.NamedUniTuple(out[0], len(out), cls)
    return types.NamedTuple(out, cls)


def config_array(x, dtype=float) -> np.ndarray:
    """A C-contiguous copy of ``x`` for a configuration struct (see
    :func:`record`; writable, because numba unboxes read-only arrays more
    slowly, but treat it as read-only)."""
    return np.array(x, dtype=dtype, order="C")


def core(func=None, *, inline: bool = True):
    """A generic ``numba.njit`` function, compiled for the argument types of
    the kernels that call it (not meant to be called from Python).
    ``inline``: numba inlines it into its callers (the fused controller
    tick is then as fast as one hand-written kernel, docs/performance.md
    "Performance"); False for the planar recursion and the fused tick's
    sensor path, which several kernels call (inlining them would multiply
    the compile time; compiled once, under its own :func:`compile_lock`)."""
    def make(f):
        disp = njit(cache=True, nogil=True,
                    inline="always" if inline else "never")(f)
        return _locked(disp)
    return make if func is None else make(func)


def _locked(disp):
    """A core function's dispatcher whose compilations take its
    :func:`compile_lock`: numba compiles a non-inlined one for a kernel's
    argument types (or loads it from the cache) while typing that kernel,
    into a cache index of its own that several kernels' compilations
    share. An inlined one is inlined without a compilation of its own (no
    cache entry, the wrapper not called); called from Python, it would
    compile into the index its kernel shares (:func:`lock_name`)."""
    compile_ = disp.compile
    name = lock_name(disp.py_func)

    def compile(sig):
        args, _ = sigutils.normalize_signature(sig)
        if tuple(args) in disp.overloads:
            return compile_(sig)
        with compile_lock(name):
            return compile_(sig)
    disp.compile = compile
    return disp


@core
def sumsq(x):
    """Σ x_i² of a vector (finite iff every entry is, unless some |x_i| >
    1e154: invalid too)."""
    s = 0.0
    for i in range(x.shape[0]):
        s += x[i] * x[i]
    return s


@core
def all_finite(x):
    """All entries of the vector ``x`` finite (by :func:`sumsq`)."""
    return math.isfinite(sumsq(x))
