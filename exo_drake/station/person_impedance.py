"""The person's joint impedance by gait phase (``person.impedance:
literature``, ``models/person_impedance.yaml``).

A stride-periodic schedule from each leg's reference phase::

    K_j(t) = m (k_swing + w(φ_leg(t)) (k_stance − k_swing))    (same for D)
    u_fb = K(t) (q_d − q) + D(t) (v_d − v)

The joints' own PD law (person.make_person_pd) carries the constant K_c
(the schedule's minimum) and D_c (its maximum, the joint's damping,
implicit in SAP); the rest enters the actuation one plant step behind,
through a ``TrajectoryAffineSystem``
(:func:`make_leg_impedance`). Relaxation over ``person.relax_strides``
from the uniform gains. Stability of the split: docs/architecture.md.
"""

# No `from __future__ import annotations`: yaml_load_typed reads the
# dataclass field types.
import dataclasses as dc
from pathlib import Path

import numpy as np
from pydrake.polynomial import Polynomial
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (Adder, MatrixGain, Multiplexer,
                                        TrajectoryAffineSystem)
from pydrake.trajectories import PathParameterizedTrajectory, PiecewisePolynomial

from exo_drake.config import checker
from exo_drake.config.checker import Table, number
from exo_drake.config.params import MODELS_DIR
from exo_drake.config.yaml_io import load_typed_yaml
from exo_drake.station.gait_fit import s5
from exo_drake.station.gait_reference import PERSON_COORDS, GaitReference
from exo_drake.config.scenario_table import MAX_DURATION
from exo_drake.config.scenario import ScenarioError

IMPEDANCE_FILE = MODELS_DIR / "person_impedance.yaml"
LEG_JOINTS = PERSON_COORDS[3:]   # left hip, knee, ankle, right hip, knee, ankle
KNOT_TIME = 0.002                # s, schedule knots (first-order hold)


@dc.dataclass
class PhaseGains:
    """Per kg of body mass: N m/(rad kg), N m s/(rad kg)."""

    stiffness: float = 1.0
    damping: float = 0.01


@dc.dataclass
class JointImpedance:
    stance: PhaseGains = dc.field(default_factory=PhaseGains)
    swing: PhaseGains = dc.field(default_factory=PhaseGains)


@dc.dataclass
class PhaseImpedance:
    """``models/person_impedance.yaml``: gains per joint and phase, the
    stance <-> swing blend window and the mass the sources were divided by."""

    reference_mass: float = 71.6
    blend_time: float = 0.06
    hip: JointImpedance = dc.field(default_factory=JointImpedance)
    knee: JointImpedance = dc.field(default_factory=JointImpedance)
    ankle: JointImpedance = dc.field(default_factory=JointImpedance)


def load_impedance(path: str | Path | None = None) -> PhaseImpedance:
    """Read and check the impedance file (default models/person_impedance.yaml)."""
    path = Path(path) if path else IMPEDANCE_FILE
    if not path.is_file():
        raise ScenarioError(f"person.impedance_file: {path} does not exist")
    try:
        imp = load_typed_yaml(PhaseImpedance, path=path,
                              defaults=PhaseImpedance())
    except ValueError as e:
        raise ScenarioError(f"person.impedance_file {path}: {e}") from e
    return validate_impedance(imp)


IMPEDANCE_TABLE: Table = (
    ("blend_time", number(0.0, 0.3, unit=" s")),
    ("reference_mass", number(30.0, 150.0, unit=" kg")),
    *((f"{j}.{ph}.{f}", spec) for j in ("hip", "knee", "ankle")
      for ph in ("stance", "swing")
      for f, spec in (("stiffness", number((1e-3, "0.001"), 100.0,
                                           unit=" N m/(rad kg)")),
                      ("damping", number((1e-4, "0.0001"), 10.0,
                                         unit=" N m s/(rad kg)")))),
)


def validate_impedance(imp: PhaseImpedance) -> PhaseImpedance:
    """``imp``, or ScenarioError naming the first field out of range."""
    return checker.check(imp, IMPEDANCE_TABLE, ScenarioError,
                         prefix="person impedance ")


def stance_weight(ref: GaitReference, phase: np.ndarray,
                  blend_time: float) -> np.ndarray:
    """w(φ): 1 in the reference's stance [0, stance_fraction), 0 in swing,
    minimum-jerk blends of ``blend_time`` centred on toe-off and heel strike
    (φ in [0, 1), periodic)."""
    phi = np.mod(np.asarray(phase, float), 1.0)
    if ref.motion != "walk":
        return np.ones_like(phi)
    h = 0.5 * blend_time / ref.period       # half window, in phase
    sf = ref.stance_fraction
    if h <= 0.0:
        return (phi < sf).astype(float)
    # Distance past toe-off / past heel strike, both wrapped to [-0.5, 0.5).
    d_to = np.mod(phi - sf + 0.5, 1.0) - 0.5
    d_hs = np.mod(phi + 0.5, 1.0) - 0.5
    w = (phi < sf).astype(float)
    near_to = np.abs(d_to) < h
    w = np.where(near_to, 1.0 - s5((d_to + h) / (2 * h)), w)
    near_hs = np.abs(d_hs) < h
    return np.where(near_hs, s5((d_hs + h) / (2 * h)), w)


def impedance_schedule(ref: GaitReference, imp: PhaseImpedance,
                       body_mass: float, t: np.ndarray):
    """(K, D), each (len(t), 6) in LEG_JOINTS order [N m/rad, N m s/rad]."""
    phases = np.array([ref.phase(ti) for ti in np.asarray(t, float)])  # (n, 2)
    K = np.zeros((len(phases), 6))
    D = np.zeros_like(K)
    for c, name in enumerate(LEG_JOINTS):
        side, joint = name.split("_")
        w = stance_weight(ref, phases[:, 0 if side == "left" else 1],
                          imp.blend_time)
        g = getattr(imp, joint)
        K[:, c] = body_mass * (g.swing.stiffness
                               + w * (g.stance.stiffness - g.swing.stiffness))
        D[:, c] = body_mass * (g.swing.damping
                               + w * (g.stance.damping - g.swing.damping))
    return K, D


def actuator_gains(imp: PhaseImpedance, body_mass: float,
                   uniform_damping: float | None = None):
    """(K_c, D_c), (6,) in LEG_JOINTS order: the constant gains of the SAP
    actuators (module doc): the schedule's minimum stiffness and maximum
    damping (``uniform_damping`` [N m s/(rad kg)] included: the
    relaxation's start)."""
    kc, dc_ = np.zeros(6), np.zeros(6)
    for c, name in enumerate(LEG_JOINTS):
        g = getattr(imp, name.split("_")[1])
        kc[c] = body_mass * min(g.stance.stiffness, g.swing.stiffness)
        dc_[c] = body_mass * max(g.stance.damping, g.swing.damping,
                                 uniform_damping or 0.0)
    return kc, dc_


def gain_trajectory(ref: GaitReference, imp: PhaseImpedance, body_mass: float,
                    *, end_time: float | None = None):
    """D(t) = [diag K(t), diag D(t)] (6 x 12) over [0, end_time + one stride],
    stride-periodic (module doc)."""
    end = (MAX_DURATION if end_time is None else float(end_time)) + ref.period
    n = int(round(ref.period / KNOT_TIME))
    t = np.linspace(0.0, ref.period, n + 1)
    K, D = impedance_schedule(ref, imp, body_mass, t)
    mats = [np.hstack([np.diag(K[i]), np.diag(D[i])]) for i in range(n + 1)]
    path = PiecewisePolynomial.FirstOrderHold(t, mats)
    strides = int(np.ceil(end / ref.period))
    saw = PiecewisePolynomial([Polynomial([0.0, 1.0])] * strides,
                              (np.arange(strides + 1) * ref.period).tolist())
    return PathParameterizedTrajectory(path, saw)


def relax_weight(t: np.ndarray, ref: GaitReference,
                 strides: float) -> np.ndarray:
    """r(t) of the relaxation (module doc): 1 in the first stride, then a
    minimum-jerk fall to 0 over ``strides`` strides."""
    s = (np.asarray(t, float) - ref.period) / (strides * ref.period)
    return 1.0 - s5(np.clip(s, 0.0, 1.0))


def relaxation_trajectory(ref: GaitReference, imp: PhaseImpedance,
                          body_mass: float, *, strides: float,
                          uniform: tuple[float, float]):
    """D_relax(t) (6 x 12) to add to :func:`gain_trajectory`'s: the gains
    K_lit(t)^(1 − r) K_uni^r − K_lit(t) (same for D), K_uni = m ×
    ``uniform`` = (joint_stiffness, joint_damping); zero from the end of the
    relaxation on (a Drake trajectory holds its last value)."""
    end = (1.0 + strides) * ref.period
    n = int(np.ceil(end / KNOT_TIME))
    t = np.linspace(0.0, end, n + 1)
    K, D = impedance_schedule(ref, imp, body_mass, t)
    r = relax_weight(t, ref, strides)[:, None]
    k_uni, d_uni = body_mass * uniform[0], body_mass * uniform[1]
    dK = K ** (1.0 - r) * k_uni ** r - K
    dD = D ** (1.0 - r) * d_uni ** r - D
    dK[-1] = dD[-1] = 0.0
    mats = [np.hstack([np.diag(dK[i]), np.diag(dD[i])]) for i in range(n + 1)]
    return PiecewisePolynomial.FirstOrderHold(t, mats)


def _zeros(rows: int, cols: int) -> PiecewisePolynomial:
    return PiecewisePolynomial(np.zeros((rows, cols)))


def make_leg_impedance(*, actuator_order: list[str], nq: int, nv: int,
                       position_indices, velocity_indices,
                       gains, implicit_gains=None):
    """The leg joints' feedback as C++ systems (module doc).

    ``gains``: a 6 x 12 trajectory D(t) (:func:`gain_trajectory`) or a
    constant 6 x 12 matrix; ``implicit_gains``: the (K_min, D_min) the
    joints' own PD law already applies (None: none is subtracted and no explicit
    torque is output). ``position_indices``/``velocity_indices``: the
    PERSON_COORDS' indices in the plant's q and v.

    Input ports: desired_state (18, ``actuator_order``), plant_state.
    Output ports: feedback_torque (6, LEG_JOINTS), the whole u_fb; with
    ``implicit_gains`` also explicit_torque_legs (6, LEG_JOINTS), the part
    beyond the actuators' own gains.
    """
    qi = np.asarray(position_indices, int)
    vi = np.asarray(velocity_indices, int)
    # e = [q_d − q, v_d − v] of the leg joints, one MatrixGain on [x_d; x].
    sel = np.zeros((12, 18 + nq + nv))
    for r, name in enumerate(LEG_JOINTS):
        a = actuator_order.index(name)
        c = PERSON_COORDS.index(name)
        sel[r, a] = 1.0
        sel[r, 18 + qi[c]] = -1.0
        sel[6 + r, 9 + a] = 1.0
        sel[6 + r, 18 + nq + vi[c]] = -1.0
    b = DiagramBuilder()
    mux = b.AddNamedSystem("mux", Multiplexer([18, nq + nv]))
    err = b.AddNamedSystem("tracking_error", MatrixGain(sel))
    b.Connect(mux.get_output_port(), err.get_input_port())
    if isinstance(gains, np.ndarray) or not isinstance(gains, (list, tuple)):
        gains = [gains]
    fb = b.AddNamedSystem("feedback", Adder(len(gains), 6))
    for i, g in enumerate(gains):
        if isinstance(g, np.ndarray):
            sys = MatrixGain(g)
        else:
            sys = TrajectoryAffineSystem(_zeros(0, 0), _zeros(0, 12),
                                         _zeros(0, 1), _zeros(6, 0), g,
                                         _zeros(6, 1))
        sys = b.AddNamedSystem(f"gains_{i}", sys)
        b.Connect(err.get_output_port(), sys.get_input_port())
        b.Connect(sys.get_output_port(), fb.get_input_port(i))
    b.ExportInput(mux.get_input_port(0), "desired_state")
    b.ExportInput(mux.get_input_port(1), "plant_state")
    b.ExportOutput(fb.get_output_port(), "feedback_torque")
    if implicit_gains is not None:
        kmin, dmin = implicit_gains
        sap = b.AddNamedSystem("implicit_part", MatrixGain(
            -np.hstack([np.diag(kmin), np.diag(dmin)])))
        b.Connect(err.get_output_port(), sap.get_input_port())
        add = b.AddNamedSystem("explicit_part", Adder(2, 6))
        b.Connect(fb.get_output_port(), add.get_input_port(0))
        b.Connect(sap.get_output_port(), add.get_input_port(1))
        b.ExportOutput(add.get_output_port(), "explicit_torque_legs")
    d = b.Build()
    d.set_name("leg_impedance")
    return d


def legs_to_actuators(actuator_order: list[str]) -> np.ndarray:
    """9 x 6 map from LEG_JOINTS order to the person's actuator order."""
    m = np.zeros((9, 6))
    for r, name in enumerate(LEG_JOINTS):
        m[actuator_order.index(name), r] = 1.0
    return m

