"""Compiled numeric kernels for the per-tick hot paths.

Explicit signatures; compiled by numba at the first call and cached on disk
(``jit``), or compiled ahead of time into one extension module per state of
the sources (``aot``, :mod:`exo_drake.dynamics.aot`), which a process loads
without importing numba. ``$EXO_DRAKE_KERNELS`` picks: ``auto`` (the
default: the ahead-of-time module when it has been built, else numba),
``jit`` or ``aot``. The systems call the kernels once at construction, so a
control loop never waits for a compilation. Inputs are read-only arrays of
any layout (``R1``, ``R2``), outputs fresh C-contiguous arrays
(``C1``..``C3``); a block's configuration is a ``NamedTuple`` typed by
:func:`record` (one native struct). The types here describe numba's types
without importing numba (:mod:`exo_drake.dynamics.jit_numba` makes them).
Each kernel is tested against the NumPy expression or the Drake model; what
a call costs: docs/history.md.
"""

from __future__ import annotations

import contextlib
import fcntl
import functools
import hashlib
import importlib.machinery
import importlib.metadata
import importlib.util
import math
import os
import re
import shutil
import threading
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from exo_drake.dynamics import KernelModeError


class KernelType:
    """A numba type, described (numba makes it only where it compiles):
    called with argument types, a :class:`Signature`."""

    def __call__(self, *args: "KernelType") -> "Signature":
        return Signature(self, tuple(args))


@dataclass(frozen=True)
class Scalar(KernelType):
    """float64, boolean, int64, or none (a kernel without a result)."""
    name: str


@dataclass(frozen=True)
class ArrayType(KernelType):
    dtype: Scalar
    ndim: int
    layout: str                 # "C" or "A"
    readonly: bool = False


@dataclass(frozen=True)
class TupleType(KernelType):
    items: tuple


@dataclass(frozen=True)
class RecordType(KernelType):
    """A ``typing.NamedTuple`` class and its fields' types (:func:`record`)."""
    cls: type
    fields: tuple


@dataclass(frozen=True)
class Signature:
    return_type: KernelType
    args: tuple


def _array(dtype: Scalar, ndim: int, layout: str,
           readonly: bool = False) -> ArrayType:
    return ArrayType(dtype, ndim, layout, readonly)


F8 = Scalar("float64")
B1 = Scalar("boolean")
I8 = Scalar("int64")
R1 = ArrayType(F8, 1, "A", readonly=True)
R2 = ArrayType(F8, 2, "A", readonly=True)
I1 = ArrayType(I8, 1, "A", readonly=True)
C1 = ArrayType(F8, 1, "C")
C2 = ArrayType(F8, 2, "C")
C3 = ArrayType(F8, 3, "C")
# The part of numba's ``types`` the kernels' modules use.
types = SimpleNamespace(Array=_array, float64=F8, boolean=B1, int64=I8,
                        void=Scalar("none"))


def Tuple(items) -> TupleType:
    """A tuple of the given types (numba's ``types.Tuple``)."""
    return TupleType(tuple(items))


def UniTuple(item: KernelType, count: int) -> TupleType:
    return TupleType((item,) * count)


__all__ = ["B1", "C1", "C2", "C3", "F8", "I1", "I8", "R1", "R2", "Tuple",
           "UniTuple", "all_finite", "config_array", "core", "kernel", "record",
           "sumsq", "types"]


_IMPORT = re.compile(rb"^\s*(?:from|import)\s+exo_drake\.([\w.]+)", re.M)
_USES_JIT = re.compile(rb"exo_drake\.dynamics\.jit\b"
                       rb"|from\s+exo_drake\.dynamics\s+import\s+jit\b")
# A module that defines compiled code: a @kernel or @core function, or one
# wrapped by a call of them.
_DEFINES = re.compile(rb"^\s*@(?:kernel|core)\b|\b(?:kernel|core)\(", re.M)


# How the kernels are compiled (numba's options, the ahead-of-time build).
COMPILER_MODULES = ("dynamics/jit.py", "dynamics/jit_numba.py",
                    "dynamics/aot_compile.py")


def kernel_sources(root: Path) -> list[Path]:
    """The modules compiled code can depend on: these three (how it is
    compiled), every module that defines a :func:`kernel` or a :func:`core`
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


def _load_aot():
    """The ahead-of-time module, loaded from :func:`aot_path` (touching the
    state, so :func:`prune_states` counts it as used)."""
    path = aot_path()
    loader = importlib.machinery.ExtensionFileLoader(AOT_MODULE, path)
    spec = importlib.util.spec_from_file_location(AOT_MODULE, path,
                                                  loader=loader)
    module = importlib.util.module_from_spec(spec)
    loader.exec_module(module)
    _enter_state()
    _leave_state()
    return module


MODE = kernel_mode()
if MODE == "aot":
    _AOT = _load_aot()
    _numba = None
else:
    _AOT = None
    from exo_drake.dynamics import jit_numba as _numba   # noqa: E402

# Every kernel of the modules imported so far: (lock name, Python
# function, signature) -- what the ahead-of-time build compiles.
KERNELS: list[tuple[str, object, Signature]] = []


def _converter(t: KernelType):
    """How a Python caller's argument becomes type ``t``: arrays of the
    dtype (lists, ints, writable or read-only arrays), floats, ints,
    booleans; anything else (a configuration struct) as it is."""
    if isinstance(t, ArrayType):
        dtype = np.dtype(t.dtype.name)

        def array(x):
            if not (isinstance(x, np.ndarray) and x.dtype == dtype):
                x = np.asarray(x, dtype=dtype)
            if x.ndim != t.ndim:    # the ahead-of-time module would not check
                raise TypeError(f"a kernel's argument has {x.ndim} "
                                f"dimensions, not {t.ndim}")
            return x
        return array
    return {"boolean": bool, "int64": int, "float64": float}.get(
        getattr(t, "name", None))


def kernel(signature: Signature):
    """A kernel called from Python, for exactly ``signature``: a Python
    caller's arguments are converted to its types (:func:`_converter`).
    With numba (``jit``), ``numba.njit`` (on-disk cache, no GIL) compiled
    at its first call -- not at import, so a process compiles (or loads
    from numba's cache) only the kernels it uses -- and never for other
    argument types; ahead of time (``aot``), the module's function.
    Decorates a function, or registers a :func:`core` function in one line
    (``torque_limit = kernel(C1(R1, F8, F8))(torque_limit_core)``: the
    kernel is the core function itself, compiled for ``signature``)."""
    def decorate(func):
        py = getattr(func, "py_func", func)      # a core function's Python
        name = lock_name(py)
        KERNELS.append((name, py, signature))
        convert = [_converter(t) for t in signature.args]
        if _AOT is not None:
            fn = getattr(_AOT, aot_name(name), None)
            if fn is None:
                raise RuntimeError(
                    f"{name}: not in the ahead-of-time kernels {aot_path()} "
                    "(rebuild them: `exo-drake kernels build`)")
            disp, entry_point = None, (lambda: fn)
        else:
            disp, entry_point = _numba.kernel_entry(py, signature, name)

        @functools.wraps(py)
        def call(*args):
            fn = entry_point()
            if disp is not None:
                fn = disp        # numba checks the converted arguments' types
            return fn(*(c(a) if c is not None else a
                        for c, a in zip(convert, args)))

        def entry():
            """The compiled function without numba's type dispatch (about
            0.5 µs per call instead of 1-10 µs with configuration structs):
            for per-tick callers that pass exactly the signature's types
            (float64 arrays of the declared dimensions; nothing is
            checked)."""
            return entry_point()

        call.dispatcher = disp
        call.entry = entry
        return call
    return decorate


_SCALARS = {"float": F8, "bool": B1, "int": I8}


def record(cls, **fields) -> RecordType:
    """The type of the ``typing.NamedTuple`` class ``cls``. Fields
    annotated ``float`` / ``bool`` / ``int`` are float64 / boolean / int64;
    the others are given in ``fields``: an int = a float array of that
    dimension, or a type (e.g. the :func:`record` of a nested
    configuration). Arrays are C-contiguous: make them with
    :func:`config_array` (numba does not convert the members of a
    struct)."""
    out = []
    for name, ann in cls.__annotations__.items():
        if name in fields:
            f = fields[name]
            out.append(ArrayType(F8, f, "C") if isinstance(f, int) else f)
            continue
        key = (ann if isinstance(ann, str)
               else getattr(ann, "__forward_arg__", None)
               or getattr(ann, "__name__", ""))
        if key not in _SCALARS:
            raise TypeError(f"{cls.__name__}.{name}: annotate float, bool "
                            "or int, or give its type in fields")
        out.append(_SCALARS[key])
    return RecordType(cls, tuple(out))


def config_array(x, dtype=float) -> np.ndarray:
    """A C-contiguous copy of ``x`` for a configuration struct (see
    :func:`record`; writable, because numba unboxes read-only arrays more
    slowly, but treat it as read-only)."""
    return np.array(x, dtype=dtype, order="C")


def core(func=None, *, inline: bool = True):
    """A generic ``numba.njit`` function, compiled for the argument types of
    the kernels that call it (not meant to be called from Python; with the
    ahead-of-time kernels it stays the Python function, compiled only into
    the module). ``inline``: numba inlines it into its callers (the fused
    controller tick is then as fast as one hand-written kernel,
    docs/performance.md "Performance"); False for the planar recursion and
    the fused tick's sensor path, which several kernels call (inlining them
    would multiply the compile time; compiled once, under its own
    :func:`compile_lock`)."""
    def make(f):
        if _numba is None:
            f.py_func = f
            return f
        return _numba.core_dispatcher(f, inline)
    return make if func is None else make(func)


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
