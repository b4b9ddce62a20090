"""Free a finished Diagram in the process that built it.

pydrake 1.51.1 ties a Diagram and each Python ``LeafSystem`` in it, and each
Python-held port and its system, into reference cycles of its own
(``ref_cycle``: a set of both objects in each object's ``__dict__``). The
cycle runs through C++ (the Diagram owns the system; the system's port
calculations hold its bound methods), so Python's garbage collector never
sees it whole: every Diagram with a Python system stays alive for the life
of the process, ≈ 13.5 MB per walk of the default scenario. The same family
as Drake issues #14387 and #22515 ("leaf systems implemented in python are
immortal").

A process that runs one walk does not care; a Dask worker of ``tune`` or
``sweep`` runs dozens. :func:`release_diagram` breaks the cycles of a
Diagram that nothing will use again, so it is freed with its last reference
(docs/performance.md, "A worker that runs many walks").
"""

from __future__ import annotations

import ctypes
import gc

from pydrake.systems.framework import Diagram, System

PEERS = "_pydrake_internal_ref_cycle_peers"


def _release_system(system: System) -> None:
    for i in range(system.num_input_ports()):
        vars(system.get_input_port(i)).pop(PEERS, None)
    for i in range(system.num_output_ports()):
        vars(system.get_output_port(i)).pop(PEERS, None)
    if isinstance(system, Diagram):
        for sub in system.GetSystems():
            _release_system(sub)
    attrs = vars(system)
    attrs.pop(PEERS, None)
    if not type(system).__module__.startswith("pydrake."):
        # A Python system's port calculations keep it alive through C++
        # (bound methods); what it holds (kernels, solver workspaces,
        # tables) goes now. An empty object of its class stays.
        attrs.clear()


def release_diagram(diagram: Diagram) -> None:
    """Break pydrake's reference cycles of ``diagram``, its subsystems (at
    every depth) and their ports, and empty its Python systems' attributes,
    so that the Diagram is freed with its last reference. Only for a
    Diagram that is finished: no Simulator, context or system of it may be
    used afterwards."""
    _release_system(diagram)


def diagrams_alive() -> int:
    """How many Diagrams this process holds, after a collection (by
    ``type``: some objects, canopen's unassigned network among them, raise
    on any attribute lookup, ``isinstance``'s ``__class__`` included)."""
    gc.collect()
    return sum(issubclass(type(o), Diagram) for o in gc.get_objects())


def return_freed_memory() -> bool:
    """Give the C heap's free pages back to the system (glibc's
    ``malloc_trim(0)``): freed large buffers, the log sink's among them,
    otherwise stay resident in the process's heap. Called when a walk's
    simulator is released, before the analysis, a trial's memory peak
    (about 1 MB there; docs/performance.md: "A trial without numba"). False
    where the C library has no ``malloc_trim``."""
    trim = getattr(ctypes.CDLL(None), "malloc_trim", None)  # the process's libc
    if trim is None:
        return False
    trim(0)
    return True
