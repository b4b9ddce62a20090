"""The X2 drives in simulation: torque saturation and true joint friction.

The one place where motor torque, friction and joint torque are related
(docs/architecture.md repeats it):

    drive (rotor + gearbox) free body, joint side of the gear:
        I_r q̈ = τ_motor − τ_fric(q̇) − τ_joint
    so the strain gauge (link side of the gearbox, Section II-A) reads
        τ_joint = τ_motor − τ_fric(q̇) − I_r q̈,
    and the links obey eq. (1) with that τ_joint:
        M q̈ + b + g = Sᵀ τ_joint + τ_int.

* ``τ_motor`` is the commanded torque on the joint side of the gear
  (the controller's ``motor_torque``), saturated here at
  ±``limits.torque_max`` (80 Nm); non-finite commands give 0.
* ``τ_fric(q̇) = c0 ⊙ tanh(q̇ / band) + c1 ⊙ q̇`` with Table III c0, c1
  points along the motion and is *subtracted*: the true friction resists
  motion. (The controller's eq. 11 ``τ_friction`` is its estimate of this
  same quantity, added to its command as compensation: τ_motor =
  τ_joint* + τ_friction.) ``band`` is ``TRUE_COULOMB_BAND`` = 0.01 rad/s,
  a narrow smoothing of sign() so the explicit force stays stable.
* ``I_r = ρ² I_rotor = 1.87 kg m²`` is in the plant's mass matrix through
  the JointActuator rotor inertia and gear ratio (exo_plant.py).

In the plant, ``τ_motor`` enters through the exo's actuation input and
``−τ_fric`` through the applied-generalized-force input. Drive "no-drive"
(the paper's passive exo): τ_motor = 0, τ_fric = 0, I_r = 0.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from exo_drake.params import ExoParams

TRUE_COULOMB_BAND = 0.01  # rad/s


class DriveModel(LeafSystem):
    """Saturation and true friction of the four drives.

    Input ports:
        motor_torque (4): commanded τ_motor [Nm], [LH, LK, RH, RK].
        plant_state (nq + nv): the station plant's state.
    Output ports:
        actuation (4): saturated τ_motor in the exo instance's actuator
            order (to the plant's actuation input for the exo).
        generalized_force (nv): −τ_fric at the exo hip/knee velocities (to
            the plant's applied-generalized-force input).
        motor_torque_applied (4), friction_torque (4): the current values,
            joint order, τ_fric positive along the motion.
        applied_window (8), acceleration_window (nv): for the strain gauge,
            the mean [τ_motor, τ_fric] applied during the last
            ``window_steps`` plant steps (recorded in step with the plant,
            period ``time_step``) and the mean joint acceleration over
            them, (q̇ now − q̇ at their start) / (n h), at the hip/knee
            velocity indices (0 elsewhere). With ``window_steps`` = control
            period / time step the gauge reads the mean link torque of one
            sample period: an integrating (anti-aliasing) converter,
            sensors.py. n = 1 gives the last step's values and the plant's
            own v̇ exactly.

    The station feeds the plant ``actuation_matrix() @ motor_torque_applied``
    and ``generalized_force_matrix() @ friction_torque`` through C++
    ``MatrixGain`` systems (the same numbers as the ``actuation`` and
    ``generalized_force`` ports, which stay for standalone use): per plant
    step the only Python calls are the friction and the record, and the
    saturation runs once per command change.
    """

    def __init__(self, params: ExoParams, *, drive_on: bool, nq: int, nv: int,
                 velocity_indices: np.ndarray, actuator_order: list[int],
                 time_step: float, window_steps: int = 1):
        super().__init__()
        if int(window_steps) < 1:
            raise ValueError(f"window_steps: must be >= 1, got {window_steps!r}")
        self._on = bool(drive_on)
        self._tmax = float(params.limits.torque_max)
        self._c0 = np.asarray(params.drive.coulomb, float)
        self._c1 = np.asarray(params.drive.viscous, float)
        self._nq, self._nv = nq, nv
        self._vi = np.asarray(velocity_indices, int)     # 4 joints in plant v
        self._xi = nq + self._vi                         # ... in plant state
        self._order = np.asarray(actuator_order, int)    # actuator k <- joint
        self._gf0 = np.zeros(nv)
        self._in_u = self.DeclareVectorInputPort("motor_torque", 4)
        self._in_x = self.DeclareVectorInputPort("plant_state", nq + nv)
        # Ring of the last n steps: [count, n x (τ_motor, τ_fric), n x q̇ at
        # the start of each step], oldest first.
        self._n, self._h = int(window_steps), float(time_step)
        self._ring = self.DeclareDiscreteState(1 + 12 * self._n)
        # Each output depends on one input only (declared, so Drake's cache
        # recomputes the saturation only when the command changes -- every
        # control period -- and the friction once per plant step).
        u_dep = {self._in_u.ticket()}
        x_dep = {self._in_x.ticket()}
        self._out_act = self.DeclareVectorOutputPort(
            "actuation", 4, self._calc_actuation, u_dep)
        self.DeclareVectorOutputPort("generalized_force", nv, self._calc_gf,
                                     x_dep)
        self._out_u = self.DeclareVectorOutputPort(
            "motor_torque_applied", 4, self._calc_applied, u_dep)
        self._out_f = self.DeclareVectorOutputPort(
            "friction_torque", 4, self._calc_friction, x_dep)
        ring_x = {self.discrete_state_ticket(self._ring), self._in_x.ticket()}
        self.DeclareVectorOutputPort(
            "applied_window", 8, self._calc_applied_window,
            {self.discrete_state_ticket(self._ring)})
        self.DeclareVectorOutputPort(
            "acceleration_window", nv, self._calc_accel_window, ring_x)
        # An *unrestricted* update, like the discrete MultibodyPlant's own
        # step (with sampled output ports): all unrestricted updates of an
        # event read the same pre-step context, so this records exactly the
        # τ_motor and τ_fric the plant applies in its step. (A discrete
        # update would run after the plant's step and see the new state.)
        self.DeclarePeriodicUnrestrictedUpdateEvent(time_step, 0.0,
                                                    self._record)

    def actuation_matrix(self) -> np.ndarray:
        """(4, 4) map motor_torque_applied (joint order) -> ``actuation``
        (the exo instance's actuator order)."""
        P = np.zeros((4, 4))
        P[np.arange(4), self._order] = 1.0
        return P

    def generalized_force_matrix(self) -> np.ndarray:
        """(nv, 4) map friction_torque -> ``generalized_force`` (−τ_fric at
        the hip/knee velocities)."""
        S = np.zeros((self._nv, 4))
        S[self._vi, np.arange(4)] = -1.0
        return S

    def applied_torque(self, u: np.ndarray) -> np.ndarray:
        if not self._on:
            return np.zeros(4)
        u = np.where(np.isfinite(u), u, 0.0)
        return np.minimum(np.maximum(u, -self._tmax), self._tmax)

    def true_friction(self, qdot: np.ndarray) -> np.ndarray:
        """τ_fric along the motion (subtracted from τ_motor)."""
        if not self._on:
            return np.zeros(4)
        return self._c0 * np.tanh(qdot / TRUE_COULOMB_BAND) + self._c1 * qdot

    def _f(self, context):
        return self.true_friction(self._in_x.Eval(context)[self._xi])

    def _calc_actuation(self, context, out: BasicVector):
        out.set_value(self.applied_torque(self._in_u.Eval(context))[self._order])

    def _calc_gf(self, context, out: BasicVector):
        gf = self._gf0.copy()
        gf[self._vi] = -self._out_f.Eval(context)
        out.set_value(gf)

    def _calc_applied(self, context, out: BasicVector):
        out.set_value(self.applied_torque(self._in_u.Eval(context)))

    def _calc_friction(self, context, out: BasicVector):
        out.set_value(self._f(context))

    def _ring_parts(self, context):
        r = context.get_discrete_state(self._ring).get_value()
        n = self._n
        count = min(int(r[0]), n)
        applied = r[1:1 + 8 * n].reshape(n, 8)[n - count:]
        qdot0 = r[1 + 8 * n:].reshape(n, 4)[n - count:]
        return count, applied, qdot0

    def _calc_applied_window(self, context, out: BasicVector):
        count, applied, _ = self._ring_parts(context)
        out.set_value(applied.mean(axis=0) if count else np.zeros(8))

    def _calc_accel_window(self, context, out: BasicVector):
        count, _, qdot0 = self._ring_parts(context)
        a = self._gf0.copy()
        if count:
            qdot = self._in_x.Eval(context)[self._xi]
            a[self._vi] = (qdot - qdot0[0]) / (count * self._h)
        out.set_value(a)

    def _record(self, context, state):
        # The cached outputs of this very context (the plant's step reads
        # the same ones): nothing is recomputed here.
        applied = np.concatenate([self._out_u.Eval(context),
                                  self._out_f.Eval(context)])
        r = context.get_discrete_state(self._ring).get_value()
        n = self._n
        new = np.empty_like(r)
        new[0] = min(r[0] + 1.0, float(n))
        new[1:1 + 8 * (n - 1)] = r[9:1 + 8 * n]
        new[1 + 8 * (n - 1):1 + 8 * n] = applied
        v0 = 1 + 8 * n
        new[v0:v0 + 4 * (n - 1)] = r[v0 + 4:]
        new[v0 + 4 * (n - 1):] = self._in_x.Eval(context)[self._xi]
        state.get_mutable_discrete_state().set_value(int(self._ring), new)
