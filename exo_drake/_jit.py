"""Compiled numeric kernels (numba) for the per-tick hot paths.

The controller tick does a few hundred floating-point operations on 5-vectors
and 5x5 matrices; with NumPy each call costs 1-5 µs of interpreter overhead
(most of a 100 µs budget, issue 7). The kernels compile those few loops
(explicit signatures, compiled at the first call and cached on disk by
numba; the systems that use them call them once at construction, so a
control loop never waits for a compilation) and are called from the same
pure functions the LeafSystems use; each is tested against the
straightforward NumPy expression or the Drake model.

Signature types: inputs are read-only arrays of any layout (``R1``, ``R2``:
they accept writable arrays too, and the read-only views of a Drake context),
outputs fresh C-contiguous arrays (``C1``, ``C2``, ``C3``).
"""

from __future__ import annotations

import functools

from numba import njit, types

F8 = types.float64
B1 = types.boolean
R1 = types.Array(F8, 1, "A", readonly=True)
R2 = types.Array(F8, 2, "A", readonly=True)
I1 = types.Array(types.int64, 1, "A", readonly=True)
C1 = types.Array(F8, 1, "C")
C2 = types.Array(F8, 2, "C")
C3 = types.Array(F8, 3, "C")
Tuple = types.Tuple
__all__ = ["B1", "C1", "C2", "C3", "F8", "I1", "R1", "R2", "Tuple",
           "UniTuple", "core", "kernel", "types"]
UniTuple = types.UniTuple


def kernel(signature):
    """A kernel called from Python: ``numba.njit`` (on-disk cache, no GIL)
    compiled for exactly ``signature`` at its first call -- not at import,
    so a process compiles (or loads from numba's cache) only the kernels it
    uses -- and never for other argument types (arguments are converted to
    the signature's, e.g. writable to read-only arrays)."""
    def decorate(func):
        disp = njit(cache=True, nogil=True)(func)
        state = {"ready": False}

        @functools.wraps(func)
        def call(*args):
            if not state["ready"]:
                disp.compile(signature)
                disp.disable_compile()
                state["ready"] = True
            return disp(*args)

        call.dispatcher = disp
        return call
    return decorate


def core(func):
    """A generic ``numba.njit`` function, compiled for the argument types of
    the kernels that call it (not meant to be called from Python)."""
    return njit(cache=True, nogil=True)(func)
