"""A simulated hanging exo for friction identification (Section II-C).

:func:`exo_drake.dynamics.model.add_exo` with the backpack welded to the
world, the ankles locked at 0, the reflected rotor inertia (ρ² J = 1.87 kg m²,
Table II) on the ``JointActuator`` s and the true friction as a generalized
force resisting motion::

    τ_f = −(c0 ⊙ tanh(θ̇ / band) + c1 ⊙ θ̇)       (c0, c1 = params.drive)

with band 0.01 rad/s. One simulation per eq. 12 amplitude, from rest; the
recording is sampled at the control period. Explicit friction is stable for
``time_step * c0 / band < 2 (ρ² J)``.
"""

from __future__ import annotations

import dataclasses as dc
from typing import Sequence

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.multibody.tree import JointActuatorIndex
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from exo_drake.dynamics.leaf_system import ExoLeafSystem
from exo_drake.config import checker
from exo_drake.config.checker import Table, number, rule
from exo_drake.experiments.friction.chirp import (AMPLITUDES, CHIRP_T,
                                                  chirp_torque)
from exo_drake.experiments.friction.data import FrictionData
from exo_drake.dynamics.model import add_exo
from exo_drake.config.params import JOINT_NAMES, ExoParams
from exo_drake.runs.diagram_release import release_diagram


@dc.dataclass
class RigConfig:
    """Chirp experiment options (defaults: Section II-C)."""

    amplitudes: Sequence[float] = AMPLITUDES  # Nm
    period: float = CHIRP_T  # s, T of eq. 12
    time_step: float = 1e-3  # s, plant step
    sample_period: float | None = None  # s, None -> params.control_period
    coulomb_band: float = 0.01  # rad/s, smoothing of the true Coulomb term
    hang_height: float = 1.5  # m, hip axis above the world origin

    def validate(self) -> "RigConfig":
        """``self``, or ValueError naming the first field out of range."""
        return checker.check(self, RIG_TABLE, ValueError, prefix="RigConfig.")


RIG_TABLE: Table = (
    ("amplitudes", rule(lambda a, c: bool(a) and all(0 < x <= 80 for x in a),
                        lambda a, c: f"each in (0, 80] Nm, got {list(a)}")),
    ("period", number(0, lo_open=True, unit=" s")),
    ("time_step", number((1e-5, "1e-5"), (5e-3, "5e-3"), unit=" s")),
    ("coulomb_band", number(0, 1, lo_open=True, unit=" rad/s")),
)


class _ChirpSource(ExoLeafSystem):
    """Output ``actuation`` (plant actuator order): eq. 12 on ``columns``."""

    def __init__(self, n_act: int, columns: Sequence[int], amplitude: float,
                 period: float):
        super().__init__()
        self._cols = list(columns)
        self._n = n_act
        self._a, self._T = float(amplitude), float(period)
        self.DeclareVectorOutputPort("actuation", n_act, self._calc)

    def _calc(self, context, out: BasicVector):
        u = np.zeros(self._n)
        u[self._cols] = chirp_torque(context.get_time(), self._a, self._T)
        out.SetFromVector(u)


class _DriveFriction(ExoLeafSystem):
    """Output ``generalized_force`` (nv): −(c0 tanh(v/band) + c1 v) on the
    hip and knee velocities, 0 elsewhere."""

    def __init__(self, nq: int, nv: int, v_index: Sequence[int],
                 c0: Sequence[float], c1: Sequence[float], band: float):
        super().__init__()
        self._nq, self._nv = nq, nv
        self._vi = np.asarray(v_index, dtype=int)
        self._c0 = np.asarray(c0, dtype=float)
        self._c1 = np.asarray(c1, dtype=float)
        self._band = float(band)
        self._x = self.DeclareVectorInputPort("state", nq + nv)
        self.DeclareVectorOutputPort("generalized_force", nv, self._calc)

    def _calc(self, context, out: BasicVector):
        x = self._x.Eval(context)
        w = x[self._nq + self._vi]
        f = np.zeros(self._nv)
        f[self._vi] = -(self._c0 * np.tanh(w / self._band) + self._c1 * w)
        out.SetFromVector(f)


def _build(params: ExoParams, cfg: RigConfig, leg: str, amplitude: float):
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, time_step=cfg.time_step)
    inst = add_exo(plant, params)
    plant.WeldFrames(plant.world_frame(),
                     plant.GetFrameByName("backpack", inst),
                     RigidTransform([0.0, 0.0, cfg.hang_height]))
    # Reflected rotor inertia before Finalize (DESIGN pitfall: actuator
    # indices of an instance are empty before Finalize).
    for i in range(plant.num_actuators()):
        act = plant.get_mutable_joint_actuator(JointActuatorIndex(i))
        if act.model_instance() == inst:
            act.set_default_rotor_inertia(params.drive.rotor_inertia)
            act.set_default_gear_ratio(params.drive.gear_ratio)
    plant.Finalize()
    joints = [plant.GetJointByName(n, inst) for n in JOINT_NAMES]
    q_idx = [j.position_start() for j in joints]
    v_idx = [j.velocity_start() for j in joints]
    # Actuator columns of the driven leg in the plant's actuation vector.
    act_cols = []
    n_act = plant.num_actuated_dofs()
    for i in range(plant.num_actuators()):
        act = plant.get_joint_actuator(JointActuatorIndex(i))
        if act.joint().name() in (f"{leg}_hip", f"{leg}_knee"):
            act_cols.append(act.input_start())
    chirp = builder.AddSystem(_ChirpSource(n_act, act_cols, amplitude,
                                           cfg.period))
    fric = builder.AddSystem(_DriveFriction(
        plant.num_positions(), plant.num_velocities(), v_idx,
        params.drive.coulomb, params.drive.viscous, cfg.coulomb_band))
    builder.Connect(chirp.get_output_port(), plant.get_actuation_input_port())
    builder.Connect(plant.get_state_output_port(), fric.get_input_port())
    builder.Connect(fric.get_output_port(),
                    plant.get_applied_generalized_force_input_port())
    dt_s = cfg.sample_period or params.control_period
    logger = LogVectorOutput(plant.get_state_output_port(), builder, dt_s)
    diagram = builder.Build()
    return diagram, plant, logger, q_idx, v_idx


def simulate_hanging_chirp(params: ExoParams, *, leg: str = "left",
                           config: RigConfig | None = None) -> FrictionData:
    """Chirp recordings of one leg, one segment per amplitude (module doc)."""
    if leg not in ("left", "right"):
        raise ValueError(f"leg: must be 'left' or 'right', got {leg!r}")
    cfg = (config or RigConfig()).validate()
    cols = [JOINT_NAMES.index(f"{leg}_hip"), JOINT_NAMES.index(f"{leg}_knee")]
    data = None
    t_offset = 0.0
    for amp in cfg.amplitudes:
        diagram, plant, logger, q_idx, v_idx = _build(params, cfg, leg, amp)
        sim = Simulator(diagram)
        ctx = sim.get_mutable_context()
        pctx = plant.GetMyMutableContextFromRoot(ctx)
        for side in ("left", "right"):
            plant.GetJointByName(f"{side}_ankle").Lock(pctx)
        sim.Initialize()
        sim.AdvanceTo(cfg.period)
        log = logger.FindLog(ctx)
        t = log.sample_times()
        x = log.data().T
        nq = plant.num_positions()
        q = x[:, q_idx]
        v = x[:, [nq + i for i in v_idx]]
        tau = np.zeros((t.size, 4))
        tau[:, cols] = chirp_torque(t, amp, cfg.period)[:, None]
        part = FrictionData(t + t_offset, q, tau, v, None,
                            np.zeros(t.size, dtype=int), source=f"rig:{leg}")
        data = part if data is None else data.concatenate(part)
        release_diagram(diagram)
        t_offset += cfg.period + (cfg.sample_period or params.control_period)
    return data

