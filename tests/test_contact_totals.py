"""The sensor sampler's contact sums from Drake's C++ contact message
(station/contact_totals.py): the kernel's parse of LCM's encoding against
hand numbers, Drake's C++ serializer against the Python encoding, and the
sums of a walk bit for bit against the contact-by-contact pass
(exo_drake.reference.contacts)."""

import numpy as np
import pytest
from drake import (lcmt_contact_results_for_viz,
                   lcmt_point_pair_contact_info_for_viz)
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from exo_drake.config.scenario import load_scenario
from exo_drake.reference.contacts import contact_totals_reference
from exo_drake.station.contact_totals import (body_message_name,
                                              contact_totals_kernel)
from exo_drake.station.station import make_station


def _contact(a, b, point, force):
    c = lcmt_point_pair_contact_info_for_viz()
    c.timestamp = 123
    c.body1_name, c.body2_name = a, b
    c.contact_point, c.contact_force = list(point), list(force)
    c.normal = [0.0, 0.0, 1.0]
    return c


def _message(contacts):
    m = lcmt_contact_results_for_viz()
    m.timestamp = 456
    m.point_pair_contact_info = contacts
    m.num_point_pair_contacts = len(contacts)
    return m


def _table(names_roles):
    """(names, starts, codes) for the kernel: name -> [world, side, plate,
    shoe]."""
    enc = [n.encode() for n in names_roles]
    names = np.frombuffer(b"".join(enc), np.uint8)
    starts = np.cumsum([0] + [len(e) for e in enc]).astype(np.int64)
    codes = np.array([c for r in names_roles.values() for c in r], np.int64)
    return names, starts, codes


def test_kernel_sums_hand_contacts():
    # world(0) and two sides; left_foot is a ground body (side 0) and
    # plate 0, right_foot side 1 and plate 1; shoes 0 and 1.
    table = _table({"world(0)": [1, -1, -1, -1],
                    "left_foot(2)": [-1, 0, 0, -1],
                    "right_foot(2)": [-1, 1, 1, -1],
                    "left_foot(3)": [-1, -1, -1, 0],
                    "right_foot(3)": [-1, -1, -1, 1]})
    msg = _message([
        # ground on the left plate, world as body A: + the force on B
        _contact("world(0)", "left_foot(2)", (0.1, 0.2, 0.0), (3.0, 0.5, 400.0)),
        # ground on the right plate, world as body B: - the force on B
        _contact("right_foot(2)", "world(0)", (0.3, -0.2, 0.0), (2.0, 0.0, -50.0)),
        # a second left ground point adds up
        _contact("world(0)", "left_foot(2)", (0.2, 0.2, 0.0), (-1.0, 0.0, 100.0)),
        # the left shoe (B) on the left plate (A): the force on the plate is
        # - the force on B; moment about -y of f at p: px fz - pz fx
        _contact("left_foot(2)", "left_foot(3)", (0.5, 0.2, 0.1), (4.0, 0.0, 200.0)),
        # the right plate (B) under the right shoe (A): + the force on B
        _contact("right_foot(3)", "right_foot(2)", (-0.2, -0.2, 0.05), (1.0, 0.0, 30.0)),
        # a name not in the table, and a pair without a role: left out
        _contact("left_shank(2)", "world(0)", (0, 0, 0), (7.0, 0.0, 7.0)),
        _contact("left_foot(3)", "right_foot(3)", (0, 0, 0), (9.0, 0.0, 9.0)),
    ])
    buf = np.frombuffer(msg.encode(), np.uint8)
    grf, shoe = contact_totals_kernel(buf, *table)
    np.testing.assert_array_equal(grf, [3.0 - 1.0, 400.0 + 100.0, -2.0, 50.0])
    # left: f = (-4, -200) at (0.5, 0.1): 0.5 * -200 - 0.1 * -4 = -99.6
    # right: f = (1, 30) at (-0.2, 0.05): -0.2 * 30 - 0.05 * 1 = -6.05
    np.testing.assert_array_equal(
        shoe, [-4.0, -200.0, 0.5 * -200.0 - 0.1 * -4.0,
               1.0, 30.0, -0.2 * 30.0 - 0.05 * 1.0])
    # no contacts: zeros
    empty = np.frombuffer(_message([]).encode(), np.uint8)
    grf, shoe = contact_totals_kernel(empty, *table)
    np.testing.assert_array_equal(grf, 0.0)
    np.testing.assert_array_equal(shoe, 0.0)


@pytest.fixture(scope="module")
def walk():
    """A station walking 1.2 s with zero motor command; its root context
    and Simulator."""
    sc = load_scenario(None, [])
    b = DiagramBuilder()
    station = make_station(sc, builder=b)
    d = b.Build()
    ctx = d.CreateDefaultContext()
    sd = station.diagram
    sd.GetInputPort("motor_torque").FixValue(sd.GetMyContextFromRoot(ctx),
                                             np.zeros(4))
    station.set_initial_state(ctx)
    sim = Simulator(d, ctx)
    sim.Initialize()
    return station, sim


def test_cpp_serializer_writes_lcm_encoding(walk):
    # Drake's C++ serializer and the Python type encode the same bytes:
    # the kernel parses LCM's encoding, whichever side wrote it.
    station, sim = walk
    sim.AdvanceTo(0.6)
    sampler = station.diagram.GetSubsystemByName("sensors")
    msg_sys = station.diagram.GetSubsystemByName("contact_message")
    value = msg_sys.get_lcm_message_output_port().EvalAbstract(
        msg_sys.GetMyContextFromRoot(sim.get_context()))
    raw = sampler._contact.serialize(value).tobytes()
    msg = lcmt_contact_results_for_viz.decode(raw)
    assert msg.num_point_pair_contacts >= 3
    assert msg.encode() == raw
    # the feet's names as the table has them
    names = {n for c in msg.point_pair_contact_info
             for n in (c.body1_name, c.body2_name)}
    feet = {body_message_name(b) for b in
            (station.exo.bodies["left_foot"], station.exo.bodies["right_foot"],
             station.person.bodies["left_foot"],
             station.person.bodies["right_foot"],
             station.plant.world_body())}
    assert names <= feet


def test_walk_sums_equal_contact_by_contact_pass(walk):
    # Every 3 ms of a walk (all four kinds of contact occur), the kernel's
    # sums from the message equal the pass over ContactResults bit for bit:
    # the same doubles summed in the same order.
    station, sim = walk
    plant, exo, person = station.plant, station.exo, station.person
    sd = station.diagram
    sampler = sd.GetSubsystemByName("sensors")
    msg_sys = sd.GetSubsystemByName("contact_message")
    bodies = dict(left_bodies=[exo.bodies["left_foot"]],
                  right_bodies=[exo.bodies["right_foot"]],
                  plates=[exo.bodies[f"{s}_foot"] for s in ("left", "right")],
                  shoes=[person.bodies[f"{s}_foot"] for s in ("left", "right")])
    seen = np.zeros(10, bool)
    t = sim.get_context().get_time()
    for k in range(1, 301):
        sim.AdvanceTo(t + 0.003 * k)
        root = sim.get_context()
        results = plant.get_contact_results_output_port().Eval(
            plant.GetMyContextFromRoot(root))
        value = msg_sys.get_lcm_message_output_port().EvalAbstract(
            msg_sys.GetMyContextFromRoot(root))
        grf, shoe = sampler._contact(value)
        ref_grf, ref_shoe = contact_totals_reference(plant, results, **bodies)
        np.testing.assert_array_equal(grf, ref_grf)
        np.testing.assert_array_equal(shoe, ref_shoe)
        seen |= np.concatenate([grf, shoe]) != 0.0
    # both plates on the ground and both shoes on their plates at times
    assert seen[[1, 3, 5, 8]].all()


def test_table_one_row_per_body(walk):
    # A body in two roles (the footplate: ground body of its side and the
    # shoe's plate) is one row of the table with both roles; the world's
    # row is "world(0)".
    station, _ = walk
    c = station.diagram.GetSubsystemByName("sensors")._contact
    names = [c.names[a:b].tobytes().decode()
             for a, b in zip(c.starts[:-1], c.starts[1:])]
    codes = dict(zip(names, c.codes.reshape(-1, 4).tolist()))
    left = body_message_name(station.exo.bodies["left_foot"])
    shoe = body_message_name(station.person.bodies["right_foot"])
    assert len(names) == len(set(names)) == 5
    assert codes["world(0)"] == [1, -1, -1, -1]
    assert codes[left] == [-1, 0, 0, -1]
    assert codes[shoe] == [-1, -1, -1, 1]


def test_one_sample_kernel_equals_the_separate_kernels(walk):
    # The sampler's one kernel per sample (sums, sensors, truth) against
    # the contact sums, measure() and the truth's packed() called one by
    # one on the same context: at t_k the plant has not stepped since the
    # sample half a step before, so both read the same state; bit for bit.
    station, sim = walk
    sd = station.diagram
    sampler = sd.GetSubsystemByName("sensors")
    msg_sys = sd.GetSubsystemByName("contact_message")
    t = sim.get_context().get_time()
    for k in range(1, 41):
        sim.AdvanceTo(t + 0.003 * k)
        root = sim.get_context()
        ctx = sampler.GetMyContextFromRoot(root)
        message = msg_sys.get_lcm_message_output_port().EvalAbstract(
            msg_sys.GetMyContextFromRoot(root))
        grf, shoe = sampler._contact(message)
        x = sampler.GetInputPort("plant_state").Eval(ctx)
        np.testing.assert_array_equal(
            sampler.GetOutputPort("samples").Eval(ctx),
            sampler.measure(ctx, grf, x))
        np.testing.assert_array_equal(
            sampler.GetOutputPort("truth").Eval(ctx),
            station.truth.packed(x, grf, shoe))
