"""The sensors sample between the plant's steps, never at one, unless
every tick is a plant step exactly (then at the tick, beside the step:
the last test).

The discrete plant steps (an unrestricted update) at m·h; a sensor sampled
at one of those instants reads the state after that step, but its sample
time offset + n·period and the plant's m·h are computed separately in
floating point and differ by one rounding in a fraction of the ticks that
changes with the exponent of t. With the sensors at t_k − h those ticks
read the state one step older: none below 64 s, half of them between 64
and 128 s, none from 256 to 512 s, and the closed loop's swing ripple
changed at exactly those times in a 10-minute walk (docs/results.md, "Long
runs"). Half a step before the tick keeps every sample h/2 = 0.75 ms away
from a plant step for any run length."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from exo_drake.config.scenario import load_scenario
from exo_drake.station.sensors import SensorSampler
from exo_drake.station.station import make_station, sensors_at_tick

SENSORS = ("sensors",)   # every sensor and the ground truth: one sampler


def test_sensor_samples_sit_half_a_step_from_every_plant_step():
    sc = load_scenario(None, [])
    station = make_station(sc)
    h, period = sc.time_step, station.params.control_period
    n = np.arange(0, int(900.0 / period))          # 15 minutes of ticks
    for name in SENSORS:
        ev = station.diagram.GetSubsystemByName(
            name).GetUniquePeriodicDiscreteUpdateAttribute()
        assert ev.period_sec() == period
        # Drake's next sample time: offset + k·period (LeafSystem).
        t = ev.offset_sec() + n * ev.period_sec()
        gap = np.abs(t - np.round(t / h) * h)
        assert gap.min() > 0.49 * h, name        # 0.75 ms at h = 1.5 ms
        # ... and half a step before the controller's tick k·period.
        np.testing.assert_allclose((t + 0.5 * h) / period,
                                   np.round((t + 0.5 * h) / period),
                                   atol=1e-9)


def test_sensors_at_the_tick_sample_at_the_plant_step_itself():
    # Where the period's double is exactly r >= 2 times the step's, tick
    # k·period and step (r·k)·h are one real number, so one double: the
    # sampler samples at the tick, beside the plant's step (an unrestricted
    # update: it reads the context before the step, as the half-step
    # sample reads the state after the step before), with no discrete
    # update and no simulator step of its own. Elsewhere (0.6 ms, 2 ms, a
    # plant step of one tick) the half-step sampler stays.
    period = 0.003
    n = np.arange(0, int(900.0 / period))          # 15 minutes of ticks
    for h, exact in ((0.0015, True), (0.001, True), (0.00075, True),
                     (0.0005, True), (0.0006, False), (0.002, False),
                     (0.003, False)):
        assert sensors_at_tick(period, h) is exact, h
        if exact:
            r = round(period / h)
            np.testing.assert_array_equal(n * period, (r * n) * h)
    sc = load_scenario(None, [])
    station = make_station(sc, sample_at_tick=True)
    assert station.sensors_at_tick
    sampler = station.diagram.GetSubsystemByName("sensors")
    assert sampler.at_tick
    assert sampler.GetUniquePeriodicDiscreteUpdateAttribute() is None
    # One simulator step per plant step: 200 in 0.3 s at 1.5 ms, against
    # 300 with the half-step sampler's own step between each tick's two.
    for st, steps in ((station, 200), (make_station(sc), 300)):
        simulator = Simulator(st.diagram)
        d = st.diagram
        d.GetInputPort("motor_torque").FixValue(
            d.GetMyContextFromRoot(simulator.get_mutable_context()),
            np.zeros(4))
        st.set_initial_state(simulator.get_mutable_context(), 0.0)
        simulator.Initialize()
        simulator.AdvanceTo(0.3)
        assert simulator.get_num_steps_taken() == steps
    # At 0.6 ms the station keeps the half-step sampler even when asked.
    odd = make_station(load_scenario(None, ["time_step=0.0006"]),
                       sample_at_tick=True)
    assert not odd.sensors_at_tick
    ev = odd.diagram.GetSubsystemByName(
        "sensors").GetUniquePeriodicDiscreteUpdateAttribute()
    assert ev.offset_sec() == period - 0.0003


def test_a_sampler_at_the_tick_takes_no_offset():
    with pytest.raises(ValueError, match="sampler at the tick has offset 0"):
        SensorSampler(None, None, period=0.003, nq=1, nv=1,
                      position_indices=[], velocity_indices=[],
                      pitch_index=0, rate_index=0, offset=0.00075,
                      at_tick=True)
