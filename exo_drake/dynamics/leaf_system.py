"""The base of every LeafSystem of the project: pydrake's, with its
witness-function lookup cached.

Drake's Simulator asks every system of a Diagram for its witness functions
again after each unrestricted update, and the discrete MultibodyPlant's
step is one (two per control tick). For a LeafSystem subclassed in Python,
pybind11's trampoline looks ``DoGetWitnessFunctions`` up on the Python
object at every such call; pydrake binds no attribute of that name, so the
lookup fails through the class's MRO each time (pybind11 remembers only
lookups that find a C++ function). Naming the base's own C++
``GetWitnessFunctions`` there makes the first lookup find a C++ function,
which pybind11 then remembers as "not overridden" for the class: Drake
runs LeafSystem's own (no witness functions) with no Python. Measured in
docs/performance.md ("Witness functions looked up once"). A subclass
that has witness functions defines its own ``DoGetWitnessFunctions`` as
with pydrake's LeafSystem.
"""

from __future__ import annotations

from pydrake.systems.framework import LeafSystem


class ExoLeafSystem(LeafSystem):
    """pydrake's ``LeafSystem``, its witness functions (none) found by
    pybind11 once per class (module docstring)."""

    DoGetWitnessFunctions = LeafSystem.GetWitnessFunctions
