"""Nothing written in Python runs at the plant step: every input of the
station's MultibodyPlant (the person's desired state and feed-forward, the
exo's actuation, the drive friction) is computed by Drake's C++ systems
(person_reference.py, drive.py). Python systems of the station (sensors,
ground truth) are evaluated only at their control-period samples or when
logged."""

import numpy as np
import pytest
from pydrake.systems.framework import Diagram, InputPortIndex

from exo_drake.config.scenario import load_scenario
from exo_drake.station import make_station


def _same(a, b) -> bool:
    return a.GetSystemPathname() == b.GetSystemPathname()


def _source_of(diagram, system, index):
    for (dst, i), src in diagram.connection_map().items():
        if _same(dst, system) and int(i) == int(index):
            return src
    return None


def _leaves_feeding(root, diagram, system, index, parents, out):
    """Leaf systems whose outputs are evaluated to give input ``index`` of
    ``system`` (a child of ``diagram``), through sub-Diagrams and every
    direct-feedthrough path; ``out``: pathname -> (leaf, output port)."""
    src = _source_of(diagram, system, index)
    if src is None:          # an input of ``diagram`` itself
        for i in range(diagram.num_input_ports()):
            if any(_same(s, system) and int(k) == int(index)
                   for s, k in diagram.GetInputPortLocators(InputPortIndex(i))):
                parent = parents.get(diagram.GetSystemPathname())
                if parent is not None:
                    _leaves_feeding(root, parent, diagram, i, parents, out)
        return
    s, k = src
    while isinstance(s, Diagram):
        sub = s
        s, k = sub.get_output_port_locator(k)
        diagram = sub
    out[s.GetSystemPathname()] = (s, s.get_output_port(int(k)))
    for j in range(s.num_input_ports()):
        if s.HasDirectFeedthrough(j, int(k)):
            _leaves_feeding(root, diagram, s, j, parents, out)


def _parents(diagram, parents):
    for child in diagram.GetSystems():
        parents[child.GetSystemPathname()] = diagram
        if isinstance(child, Diagram):
            _parents(child, parents)
    return parents


@pytest.mark.parametrize("overrides", [
    [], ["person.impedance=literature", "person.learn_feedforward=true"]],
    ids=["default", "literature-learning"])
def test_plant_inputs_come_from_cpp_systems_only(overrides):
    """Walk upstream from each of the plant's connected inputs; every leaf
    system evaluated on the way is a Drake C++ class (its Python type is
    defined in pydrake, not in exo_drake). The drive and the person's
    reference are reached (so the walk works), and no Python system; with
    the literature impedance and learning also the gain schedule and the
    learnt feed-forward's ZeroOrderHold (the learner itself runs only at
    the hold's samples)."""
    st = make_station(load_scenario(None, overrides))
    d, plant = st.diagram, st.plant
    ctx = d.CreateDefaultContext()
    d.GetInputPort("motor_torque").FixValue(ctx, np.zeros(4))
    parents = _parents(d, {})
    found = {}
    for j in range(plant.num_input_ports()):
        _leaves_feeding(d, d, plant, j, parents, found)
    names = sorted(found)
    assert any("drive" in n and "friction" in n for n in names), names
    assert any("person_reference" in n and "stride" in n for n in names), names
    assert any("saturation" in n for n in names), names
    if overrides:
        assert any("leg_impedance" in n and "gains_0" in n for n in names)
        assert any("feedforward_learning" in n and "hold" in n
                   for n in names), names
    python = [n for n, (leaf, _) in found.items()
              if type(leaf).__module__.startswith("exo_drake")]
    assert python == [], python
