"""Shared helpers of the station tests: build a station from scenario
overrides, run it with zero motor command, return logged signals."""

from __future__ import annotations

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from exo_drake.config.scenario import load_scenario
from exo_drake.station.station import make_station

LOGGED = ("tau_int_true", "tau_int_joint_true", "grf_true", "alpha_true",
          "human_joint_torque", "backpack_pitch", "joint_position",
          "joint_torque_measured", "joint_torque_link", "motor_torque_applied",
          "friction_torque", "reference_stance", "plant_state")


def run_station(overrides=(), *, duration: float, log_period: float = 0.003,
                command=None, gait_file: str | None = None):
    """Simulate ``duration`` s; returns (station, logs dict with "t")."""
    ov = list(overrides)
    if gait_file:
        ov.append(f"person.gait_file={gait_file}")
    scenario = load_scenario(None, ov)
    builder = DiagramBuilder()
    station = make_station(scenario, builder=builder)
    d = station.diagram
    sinks = {n: LogVectorOutput(d.GetOutputPort(n), builder, log_period)
             for n in LOGGED}
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    u = np.zeros(4) if command is None else np.asarray(command, float)
    d.GetInputPort("motor_torque").FixValue(d.GetMyContextFromRoot(ctx), u)
    station.set_initial_state(ctx)
    sim = Simulator(diagram, ctx)
    sim.Initialize()
    sim.AdvanceTo(duration)
    logs = {n: s.FindLog(ctx).data().T.copy() for n, s in sinks.items()}
    logs["t"] = sinks["grf_true"].FindLog(ctx).sample_times().copy()
    return station, logs


def body_point_track(station, x_log, body, point) -> np.ndarray:
    """World position (N, 3) of a body-fixed point along a logged state."""
    plant = station.plant
    ctx = plant.CreateDefaultContext()
    out = np.zeros((len(x_log), 3))
    p = np.asarray(point, float).reshape(3, 1)
    for k, x in enumerate(x_log):
        plant.SetPositionsAndVelocities(ctx, x)
        out[k] = plant.CalcPointsPositions(ctx, body.body_frame(), p,
                                           plant.world_frame()).ravel()
    return out


def contact_segments(z: np.ndarray, *, threshold: float = 0.002,
                     min_len: int = 20) -> list[np.ndarray]:
    """Index runs where a contact point is on the ground (z < threshold)."""
    idx = np.where(z < threshold)[0]
    if len(idx) == 0:
        return []
    runs = np.split(idx, np.where(np.diff(idx) > 1)[0] + 1)
    return [r for r in runs if len(r) >= min_len]


def heel_strikes(t: np.ndarray, fz: np.ndarray, *, threshold: float = 100.0,
                 swing_force: float = 20.0, min_swing: float = 0.3) -> np.ndarray:
    """Heel strikes: the first time the vertical force exceeds ``threshold``
    after a swing (force below ``swing_force`` for at least ``min_swing``
    s). Contact bounces right after a strike are not new strikes."""
    out, swing_since = [], None
    for ti, f in zip(t, fz):
        if f < swing_force:
            swing_since = ti if swing_since is None else swing_since
        elif f > threshold and swing_since is not None:
            if ti - swing_since >= min_swing:
                out.append(ti)
            swing_since = None
    return np.array(out)
