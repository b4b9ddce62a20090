"""The kernels compiled by numba as a process needs them (``jit`` mode of
:mod:`exo_drake.dynamics.jit`): numba's types of the declared ones, its
dispatchers, the content-keyed on-disk cache, and the per-function compile
locks around numba's compilations. Imported only when a process compiles
(or loads numba's cache), never with the ahead-of-time kernels."""

from __future__ import annotations

import functools
import hashlib
import os
from pathlib import Path

from numba import njit, types
from numba.core import sigutils
from numba.core.caching import CacheImpl, _CacheLocator

from exo_drake.dynamics import kernel_cache, kernel_types as kt


@functools.lru_cache(maxsize=None)
def to_numba(t):
    """numba's type (or signature) of a :mod:`~exo_drake.dynamics.jit`
    type: a struct whose fields have one type is a ``NamedUniTuple``, as
    ``numba.typeof`` types its value."""
    if isinstance(t, kt.Signature):
        return to_numba(t.return_type)(*(to_numba(a) for a in t.args))
    if isinstance(t, kt.Scalar):
        return getattr(types, t.name)
    if isinstance(t, kt.ArrayType):
        return types.Array(to_numba(t.dtype), t.ndim, t.layout,
                           readonly=t.readonly)
    if isinstance(t, kt.TupleType):
        return types.Tuple([to_numba(x) for x in t.items])
    if isinstance(t, kt.RecordType):
        fields = [to_numba(f) for f in t.fields]
        if all(f == fields[0] for f in fields):
            return types.NamedUniTuple(fields[0], len(fields), t.cls)
        return types.NamedTuple(fields, t.cls)
    raise TypeError(f"not a kernel type: {t!r}")


def release_linking_module(cres) -> None:
    """Free the LLVM module numba keeps beside a compiled function's machine
    code so that other compiled code can link (inline) it: the library's
    bitcode, parsed back into LLVM IR when the function is loaded from the
    cache (``CodeLibrary._shared_module``). For the 11 kernels of a default
    trial that IR is 13 MB of resident memory (1.5 MB of bitcode, 1.1 MB of
    it the fused WECC tick's two kernels; docs/performance.md, "A trial's
    peak memory: the log and the analysis"). Only for a kernel: a
    dispatcher of its own, called from Python alone (compiled code calls
    the :func:`~exo_drake.dynamics.jit.core` function, a different
    dispatcher) and closed to compilation after its one signature, so
    nothing links against it again; its machine code and entry point stay
    as they are."""
    lib = cres.library
    if getattr(lib, "_shared_module", None) is not None:
        lib._shared_module = None


def kernel_entry(py, signature, name: str):
    """(numba's dispatcher of the Python function ``py``, a function giving
    its entry point for ``signature``): compiled, or loaded from the cache,
    at the first call, under the kernel's compile lock, then closed to
    other signatures."""
    disp = njit(cache=True, nogil=True)(py)
    sig = to_numba(signature)
    state = {"entry": None}

    def entry_point():
        if state["entry"] is None:
            with kernel_cache.compile_lock(name):
                disp.compile(sig)
            disp.disable_compile()
            cres = disp.overloads[sig.args]
            release_linking_module(cres)
            state["entry"] = cres.entry_point
        return state["entry"]
    return disp, entry_point


def core_dispatcher(f, inline: bool):
    """numba's dispatcher of a :func:`~exo_drake.dynamics.jit.core`
    function, its compilations under its own lock (:func:`_locked`)."""
    disp = njit(cache=True, nogil=True,
                inline="always" if inline else "never")(f)
    return _locked(disp)


def _locked(disp):
    """A core function's dispatcher whose compilations take its
    :func:`~exo_drake.dynamics.kernel_cache.compile_lock`: numba compiles a
    non-inlined one for a kernel's argument types (or loads it from the
    cache) while typing that kernel, into a cache index of its own that
    several kernels' compilations share. An inlined one is inlined without
    a compilation of its own (no cache entry, the wrapper not called);
    called from Python, it would compile into the index its kernel shares
    (:func:`~exo_drake.dynamics.kernel_cache.lock_name`)."""
    compile_ = disp.compile
    name = kernel_cache.lock_name(disp.py_func)

    def compile(sig):
        args, _ = sigutils.normalize_signature(sig)
        if tuple(args) in disp.overloads:
            return compile_(sig)
        with kernel_cache.compile_lock(name):
            return compile_(sig)
    disp.compile = compile
    return disp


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
    docs/performance.md). Here the folder is ``kernel_cache.CACHE_DIR`` (the hash of
    every module compiled code can depend on, and the compiler's versions)
    plus the module's path inside the package; the index is stamped with a
    hash of the module's bytes; entries are keyed by numba as before (the
    function's name and first line, its bytecode, the signature, the
    target CPU). Registered first in numba's list of locators when this
    module is imported; it claims only files inside the package."""

    def __init__(self, py_func, py_file: str, rel: Path):
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno
        self._cache_path = os.path.join(kernel_cache.CACHE_DIR, *rel.parent.parts)

    def get_cache_path(self) -> str:
        return self._cache_path

    def get_source_stamp(self) -> str:
        return _file_hash(self._py_file)

    def get_disambiguator(self) -> str:
        return str(self._lineno)

    @classmethod
    def from_function(cls, py_func, py_file):
        try:
            rel = Path(py_file).resolve().relative_to(kernel_cache.ROOT)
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

if ContentCacheLocator not in CacheImpl._locator_classes:
    CacheImpl._locator_classes.insert(0, ContentCacheLocator)
