"""The person's reference and feed-forward as Drake trajectory sources
(station/person_reference.py) against the Python evaluation they replace:
the periodic cubic spline through one stride's samples, evaluated at
t mod T, plus the pelvis's forward ramp v t."""

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder

from exo_drake.config.scenario import load_scenario
from exo_drake.station.person_reference import (make_person_reference,
                                                stride_spline)
from exo_drake.config.scenario_table import MAX_DURATION
from exo_drake.station.assembly import add_station_plant


@pytest.fixture(scope="module")
def station_plant():
    return add_station_plant(DiagramBuilder(), load_scenario(None))


def _python_reference(ref, ff, order):
    """The former Python LeafSystem's evaluation (scipy spline at t mod T,
    ramp added to pelvis_x and its rate)."""
    spline = stride_spline(ref, ff, order)
    x = order.index("pelvis_x")

    def at(t):
        y = spline(t % ref.period)
        y[x] += ref.speed * t
        y[9 + x] += ref.speed
        return y
    return at


def test_trajectory_sources_equal_the_python_reference(station_plant):
    """Desired state (18) and feed-forward (9) at random times of a 65 s
    trial, at and next to every stride boundary k T of the first 20
    strides, and near the longest trial (MAX_DURATION): equal to the
    Python evaluation to 1e-9 (relative to 1 + |value|; both are the same
    cubic pieces, only rounding differs). The actuator order is the plant's
    (not PERSON_COORDS), as the station wires it."""
    sp = station_plant
    ref, ff = sp.reference, sp.feedforward
    order = [n for n, _ in sorted(sp.person.actuators.items(),
                                  key=lambda kv: int(kv[1].index()))]
    d = make_person_reference(ref, ff, actuator_order=order)
    ctx = d.CreateDefaultContext()
    ports = [d.GetOutputPort(n) for n in
             ("desired_state", "feedforward", "desired_state_and_feedforward")]
    old = _python_reference(ref, ff, order)
    rng = np.random.default_rng(0)
    k = np.arange(20) * ref.period
    ts = np.concatenate([rng.uniform(0.0, 65.0, 500), k, k + 1e-9,
                         k[1:] - 1e-9, [MAX_DURATION - 0.7, MAX_DURATION]])
    worst = 0.0
    for t in ts:
        ctx.SetTime(t)
        q_v, tau, both = (p.Eval(ctx) for p in ports)
        np.testing.assert_array_equal(both, np.concatenate([q_v, tau]))
        b = old(t)
        worst = max(worst, np.max(np.abs(both - b) / (1.0 + np.abs(b))))
    assert worst < 1e-9, worst
    # The desired pelvis_x keeps walking: v t at the longest trial.
    ctx.SetTime(MAX_DURATION)
    x = order.index("pelvis_x")
    assert ports[0].Eval(ctx)[x] == pytest.approx(ref.speed * MAX_DURATION,
                                                  abs=0.5)


def test_desired_positions_are_the_gait_reference(station_plant):
    """The desired positions are GaitReference.evaluate's q (the same
    spline through the same samples) to 1e-9 rad / m."""
    sp = station_plant
    ref, ff = sp.reference, sp.feedforward
    d = make_person_reference(ref, ff)            # PERSON_COORDS order
    ctx = d.CreateDefaultContext()
    port = d.GetOutputPort("desired_state")
    for t in np.random.default_rng(1).uniform(0.0, 65.0, 200):
        ctx.SetTime(t)
        np.testing.assert_allclose(port.Eval(ctx)[:9], ref.evaluate(t)[0],
                                   rtol=0.0, atol=1e-9)


def test_phase_and_stance_outputs(station_plant):
    """reference_phase / reference_stance are GaitReference.phase and
    in_stance: at t = 0.3 T the left leg is at phase 0.3 (stance), the
    right at 0.8 (swing, stance fraction ~0.6)."""
    ref = station_plant.reference
    d = make_person_reference(ref, station_plant.feedforward)
    ctx = d.CreateDefaultContext()
    ctx.SetTime(0.3 * ref.period)
    np.testing.assert_allclose(d.GetOutputPort("reference_phase").Eval(ctx),
                               [0.3, 0.8], atol=1e-12)
    np.testing.assert_array_equal(
        d.GetOutputPort("reference_stance").Eval(ctx),
        ref.in_stance(0.3 * ref.period))
    np.testing.assert_array_equal(
        d.GetOutputPort("reference_stance").Eval(ctx), [1.0, 0.0])
