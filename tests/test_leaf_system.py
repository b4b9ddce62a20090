"""ExoLeafSystem (dynamics/leaf_system.py): pydrake's LeafSystem with its
witness-function lookup found once per class; every LeafSystem of the
project derives from it, and a subclass's own witness functions still
reach the Simulator."""

import ast
from pathlib import Path

from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import (LeafSystem, PublishEvent,
                                       WitnessFunctionDirection)

import exo_drake
from exo_drake.dynamics.leaf_system import ExoLeafSystem

PACKAGE = Path(exo_drake.__file__).parent


def test_every_leaf_system_of_the_project_derives_from_the_base():
    direct = []
    for path in PACKAGE.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ClassDef) and any(
                    isinstance(b, ast.Name) and b.id == "LeafSystem"
                    for b in node.bases):
                direct.append(f"{path.relative_to(PACKAGE)}:{node.name}")
    assert direct == ["dynamics/leaf_system.py:ExoLeafSystem"]


class _Quiet(ExoLeafSystem):
    def __init__(self):
        super().__init__()
        self.DeclareContinuousState(1)


class _Crossing(_Quiet):
    """x' = 1 from x = -1: its witness x crosses zero at t = 1."""

    def __init__(self):
        super().__init__()
        self.crossed = []
        self._w = self.MakeWitnessFunction(
            "x", WitnessFunctionDirection.kNegativeThenNonNegative,
            lambda c: c.get_continuous_state_vector()[0],
            PublishEvent(lambda c, e: self.crossed.append(c.get_time())))

    def DoCalcTimeDerivatives(self, context, derivatives):
        derivatives.get_mutable_vector().SetAtIndex(0, 1.0)

    def DoGetWitnessFunctions(self, context):
        return [self._w]


def test_no_witness_functions_unless_a_subclass_has_its_own():
    quiet = _Quiet()
    assert quiet.GetWitnessFunctions(quiet.CreateDefaultContext()) == []
    # The name pybind11's trampoline looks up: pydrake's LeafSystem has
    # none; the base names the C++ GetWitnessFunctions there.
    assert not hasattr(LeafSystem, "DoGetWitnessFunctions")
    assert ExoLeafSystem.DoGetWitnessFunctions is LeafSystem.GetWitnessFunctions
    crossing = _Crossing()
    sim = Simulator(crossing)
    sim.get_mutable_context().SetContinuousState([-1.0])
    sim.get_mutable_context().SetAccuracy(1e-8)
    sim.Initialize()
    sim.AdvanceTo(2.0)
    assert len(crossing.crossed) == 1
    assert abs(crossing.crossed[0] - 1.0) < 1e-6   # x = t - 1 crosses at 1 s
