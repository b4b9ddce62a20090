"""The person's reference and feed-forward as Drake trajectory sources.

The 27 signals [q_d − ramp, v_d − ramp rate, feed-forward] of one stride are
a periodic cubic spline in a ``PiecewisePolynomial``, repeated by a
``PathParameterizedTrajectory`` with the sawtooth s(t) = t − k T; the
pelvis's forward ramp is a second source, added. Built for t in
[0, ``end_time``]; no Python at the plant step. :class:`ReferencePhase`
outputs the gait phase and stance flags (evaluated only when read).
"""

from __future__ import annotations

import numpy as np
from pydrake.polynomial import Polynomial
from pydrake.systems.framework import BasicVector, DiagramBuilder
from pydrake.systems.primitives import Adder, Demultiplexer, TrajectorySource
from pydrake.trajectories import PathParameterizedTrajectory, PiecewisePolynomial

from exo_drake.dynamics.leaf_system import ExoLeafSystem
from exo_drake.station.gait_reference import PERSON_COORDS, GaitReference
from exo_drake.station.periodic_spline import PeriodicCubicSpline
from exo_drake.station.person import FeedForward
from exo_drake.config.scenario_table import MAX_DURATION


def stride_spline(ref: GaitReference, ff: FeedForward,
                  actuator_order: list[str] | None = None
                  ) -> PeriodicCubicSpline:
    """Periodic cubic spline over one stride of the 27 signals [q_d, v_d,
    feed-forward] in ``actuator_order`` (default PERSON_COORDS), with the
    pelvis ramp v t (and v) taken out of pelvis_x."""
    order = actuator_order or list(PERSON_COORDS)
    perm = np.array([PERSON_COORDS.index(c) for c in order])
    q = ref.q_samples.copy()
    q[:, 0] -= ref.speed * ref.t
    v = ref.v_samples.copy()
    v[:, 0] -= ref.speed
    data = np.hstack([q[:, perm], v[:, perm], ff.tau[:, perm]])
    tt = np.append(ref.t, ref.period)
    return PeriodicCubicSpline(tt, np.vstack([data, data[:1]]))


def reference_trajectories(ref: GaitReference, ff: FeedForward,
                           actuator_order: list[str] | None = None, *,
                           end_time: float | None = None):
    """(periodic part, ramp) of the 27-signal reference (module doc): a
    ``PathParameterizedTrajectory`` and a ``PiecewisePolynomial``."""
    order = actuator_order or list(PERSON_COORDS)
    end = (MAX_DURATION if end_time is None else float(end_time)) + ref.period
    spline = stride_spline(ref, ff, order)
    breaks = spline.x
    # Hermite data of each cubic piece at its start (value c3, slope c2)
    # and, for the last knot, the periodic wrap (= the first).
    c = spline.c                                   # (4, N, 27)
    y = np.vstack([c[3], c[3][:1]]).T              # (27, N + 1)
    yd = np.vstack([c[2], c[2][:1]]).T
    path = PiecewisePolynomial.CubicHermite(breaks, y, yd)
    strides = int(np.ceil(end / ref.period))
    saw_breaks = np.arange(strides + 1) * ref.period
    saw = PiecewisePolynomial([Polynomial([0.0, 1.0])] * strides,
                              saw_breaks.tolist())
    periodic = PathParameterizedTrajectory(path, saw)
    x_col = order.index("pelvis_x")
    ramp = np.full((27, 1), Polynomial(0.0), dtype=object)
    ramp[x_col, 0] = Polynomial([0.0, ref.speed])
    ramp[9 + x_col, 0] = Polynomial(ref.speed)
    ramp_traj = PiecewisePolynomial([ramp], [0.0, saw_breaks[-1]])
    return periodic, ramp_traj


class ReferencePhase(ExoLeafSystem):
    """Gait phase and stance flags of the reference (time only).

    .. pydrake_system::

        name: ReferencePhase
        output_ports:
        - reference_phase
        - reference_stance

    Output ports:
        reference_phase (2): gait phase [left, right] in [0, 1).
        reference_stance (2): 1 where that leg's reference is in stance.
    """

    def __init__(self, ref: GaitReference):
        super().__init__()
        self._ref = ref
        t_only = {self.time_ticket()}
        self.DeclareVectorOutputPort("reference_phase", 2, self._calc_phase,
                                     t_only)
        self.DeclareVectorOutputPort("reference_stance", 2,
                                     self._calc_stance, t_only)

    def _calc_phase(self, context, out: BasicVector):
        out.SetFromVector(self._ref.phase(context.get_time()))

    def _calc_stance(self, context, out: BasicVector):
        out.SetFromVector(self._ref.in_stance(context.get_time()))


def make_person_reference(ref: GaitReference, ff: FeedForward, *,
                          actuator_order: list[str] | None = None,
                          end_time: float | None = None,
                          phase_outputs: bool = True):
    """The reference Diagram (module doc).

    Output ports: desired_state (18) [q_d, v_d] and feedforward (9) in
    ``actuator_order`` (default PERSON_COORDS) -- the plant's desired-state
    and actuation inputs of the person --, desired_state_and_feedforward
    (27) (both), and with ``phase_outputs`` reference_phase (2),
    reference_stance (2) (:class:`ReferencePhase`, the one Python system).
    """
    periodic, ramp = reference_trajectories(ref, ff, actuator_order,
                                            end_time=end_time)
    b = DiagramBuilder()
    src = b.AddNamedSystem("stride", TrajectorySource(periodic))
    drift = b.AddNamedSystem("pelvis_ramp", TrajectorySource(ramp))
    add = b.AddNamedSystem("sum", Adder(2, 27))
    b.Connect(src.get_output_port(), add.get_input_port(0))
    b.Connect(drift.get_output_port(), add.get_input_port(1))
    split = b.AddNamedSystem("split", Demultiplexer([18, 9]))
    b.Connect(add.get_output_port(), split.get_input_port())
    b.ExportOutput(split.get_output_port(0), "desired_state")
    b.ExportOutput(split.get_output_port(1), "feedforward")
    b.ExportOutput(add.get_output_port(), "desired_state_and_feedforward")
    if phase_outputs:
        phase = b.AddNamedSystem("phase", ReferencePhase(ref))
        b.ExportOutput(phase.GetOutputPort("reference_phase"),
                       "reference_phase")
        b.ExportOutput(phase.GetOutputPort("reference_stance"),
                       "reference_stance")
    d = b.Build()
    d.set_name("person_reference")
    return d
