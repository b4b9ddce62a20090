"""The sensors sample between the plant's steps, never at one.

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

from exo_drake.config.scenario import load_scenario
from exo_drake.station.station import make_station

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
