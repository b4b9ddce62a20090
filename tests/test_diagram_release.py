"""Finished Diagrams are freed in the process that built them
(runs/diagram_release.py): pydrake 1.51.1 keeps a Diagram with a Python
LeafSystem alive for the life of the process (a reference cycle through
C++), ≈ 13.5 MB per default walk, which a tune or sweep worker running
dozens of walks accumulates. Expected: after ``release_diagram`` the
Diagram and its Python systems' attributes are gone; ``run_simulation``
and the friction rig's chirp leave no Diagram behind, and a second walk in
the same process logs what the first did, bit for bit."""

from __future__ import annotations

import gc
import weakref

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem

from exo_drake.config.params import load_params
from exo_drake.config.scenario import load_scenario
from exo_drake.experiments.friction.rig import RigConfig, simulate_hanging_chirp
from exo_drake.runs.diagram_release import diagrams_alive, release_diagram
from exo_drake.runs.simulation import run_simulation


class _Doubler(LeafSystem):
    """A Python system of the shape that is kept alive: an input port held
    as an attribute, an output port computed by a bound method."""

    def __init__(self) -> None:
        super().__init__()
        self._u = self.DeclareVectorInputPort("u", 1)
        self.payload = np.zeros(100_000)
        self.DeclareVectorOutputPort("y", 1, self._calc)

    def _calc(self, context, output) -> None:
        output.SetAtIndex(0, 2.0 * self._u.Eval(context)[0])


def _nested() -> tuple[Diagram, _Doubler]:
    inner = DiagramBuilder()
    doubler = inner.AddNamedSystem("doubler", _Doubler())
    inner.ExportInput(doubler.get_input_port(), "u")
    inner.ExportOutput(doubler.get_output_port(), "y")
    outer = DiagramBuilder()
    sub = outer.AddNamedSystem("inner", inner.Build())
    outer.ExportInput(sub.get_input_port(), "u")
    outer.ExportOutput(sub.get_output_port(), "y")
    d = outer.Build()
    sim = Simulator(d)
    d.get_input_port().FixValue(sim.get_mutable_context(), [1.5])
    sim.AdvanceTo(0.1)
    assert d.get_output_port().Eval(sim.get_context())[0] == 3.0
    return d, doubler


def test_pydrake_keeps_the_diagram_and_release_frees_it():
    d, doubler = _nested()
    kept, system = weakref.ref(d), weakref.ref(doubler)
    payload = weakref.ref(doubler.payload)
    del d, doubler
    gc.collect()
    # pydrake 1.51.1: still alive with no reference of ours (if a newer
    # pydrake frees it, release_diagram is no longer needed)
    assert kept() is not None and system() is not None
    alive = diagrams_alive()
    release_diagram(kept())
    gc.collect()
    assert kept() is None and payload() is None
    assert diagrams_alive() == alive - 2     # the outer and the inner one
    # its output port's bound method, held from C++, still holds the
    # Python system: an empty object of its class
    assert system() is not None and vars(system()) == {}


def test_walks_in_one_process_leave_no_diagram_and_log_the_same():
    sc = load_scenario(None, ["duration=0.3"])
    before = diagrams_alive()
    first = run_simulation(sc)
    assert diagrams_alive() == before     # was + 6 per walk (the simulation,
    #                                  station, reference, controller, ...)
    second = run_simulation(sc)
    assert diagrams_alive() == before
    assert first.log.keys() == second.log.keys()
    for k in first.log:
        np.testing.assert_array_equal(first.log[k], second.log[k], err_msg=k)


def test_the_chirp_rig_leaves_no_diagram():
    before = diagrams_alive()
    data = simulate_hanging_chirp(
        load_params(), leg="left",
        config=RigConfig(amplitudes=(10.0, 20.0), period=0.2))
    assert diagrams_alive() == before     # was + 1 per amplitude
    # two 0.2 s segments sampled at the 3 ms control period (0, 3, ...,
    # 198 ms): 2 x 67 samples
    assert data.t.size == 2 * 67 and np.isfinite(data.q).all()
