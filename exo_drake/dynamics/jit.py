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
import functools
import importlib.machinery
import importlib.util
import math
import pickle

import numpy as np

from exo_drake.dynamics import kernel_cache
from exo_drake.dynamics.kernel_cache import aot_name, aot_path, lock_name
from exo_drake.dynamics.kernel_types import (B1, C1, C2, C3, F8, I1, I8, R1,
                                             R2, U1, ArrayType, KernelType,
                                             Signature, Tuple, UniTuple,
                                             record, types)

__all__ = ["B1", "C1", "C2", "C3", "F8", "I1", "I8", "R1", "R2", "U1", "Tuple",
           "UniTuple", "all_finite", "config_array", "core", "kernel", "record",
           "sumsq", "types"]


def _load_aot():
    """The ahead-of-time module, loaded from :func:`aot_path` (touching the
    state, so :func:`prune_states` counts it as used)."""
    path = aot_path()
    name = kernel_cache.AOT_MODULE
    loader = importlib.machinery.ExtensionFileLoader(name, path)
    spec = importlib.util.spec_from_file_location(name, path,
                                                  loader=loader)
    with _class_pickles_once():   # an extension initializes as it is made
        module = importlib.util.module_from_spec(spec)
        loader.exec_module(module)
    kernel_cache.touch_state()
    return module


# The classes the ahead-of-time runtime has unpickled (_class_pickles_once).
AOT_CLASSES: dict[bytes, type] = {}


@contextlib.contextmanager
def _class_pickles_once():
    """numba's ahead-of-time runtime (``numba_unpickle``) looks up
    ``pickle.loads`` at its first use, the module's initialization (which
    unpickles the kernels' environments), and then unpickles the array
    class with it at every array a kernel returns (in
    ``NRT_adapt_ndarray_to_python``: about 0.6 µs hot, four times per
    closed-loop tick; numba's own runtime memoizes it). While the module
    initializes, ``pickle.loads`` is one that keeps the classes it
    unpickles (a class unpickles to the one object anyway, so it is
    returned again) and unpickles anything else as ``pickle.loads`` does;
    Python's ``pickle.loads`` is back in place after it."""
    keep = pickle.loads

    def loads(data):
        cls = AOT_CLASSES.get(data)
        if cls is None:
            obj = keep(data)
            if not isinstance(obj, type):
                return obj
            AOT_CLASSES[data] = cls = obj
        return cls

    pickle.loads = loads
    try:
        yield
    finally:
        pickle.loads = keep


MODE = kernel_cache.kernel_mode()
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
