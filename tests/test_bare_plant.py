"""The bench's bare plant (station/bare_plant.py): the station's plant and
the person's C++ reference, no Python system, from the station's initial
state; the person walks its reference with the passive exo."""

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram

from exo_drake.config.scenario import load_scenario
from exo_drake.station.bare_plant import make_bare_plant
from exo_drake.station.person import person_coordinate_map
import pytest

pytestmark = pytest.mark.slow  # closed-loop simulations: -m 'not slow' skips


def _leaves(d):
    for s in d.GetSystems():
        yield from (_leaves(s) if isinstance(s, Diagram) else (s,))


def test_bare_plant_walks_without_python_systems():
    s = load_scenario(None)
    bare = make_bare_plant(s)
    assert [type(x).__module__ for x in _leaves(bare.diagram)
            if type(x).__module__.startswith("exo_drake")] == []
    sim = Simulator(bare.diagram)
    root = sim.get_mutable_context()
    bare.set_initial_state(root)
    sim.Initialize()
    plant = bare.parts.plant
    ctx = plant.GetMyContextFromRoot(root)
    np.testing.assert_array_equal(plant.GetPositionsAndVelocities(ctx),
                                  bare.initial_state)
    sim.AdvanceTo(0.6)
    qi, _ = person_coordinate_map(plant, bare.parts.person)
    q = plant.GetPositions(ctx)[qi]
    q_ref = bare.parts.reference.evaluate(0.6)[0]
    # The pelvis follows the rail's reference (0.6 s at 1.1 km/h: about
    # 0.18 m forward) to within 1 cm, the leg joints theirs within 3 deg.
    walked = q_ref[0] - bare.parts.reference.evaluate(0.0)[0][0]
    assert 0.1 < walked < 0.3, walked
    assert abs(q[0] - q_ref[0]) < 0.01, (q[0], q_ref[0])
    assert np.max(np.abs(q[3:] - q_ref[3:])) < np.deg2rad(3.0), q - q_ref
