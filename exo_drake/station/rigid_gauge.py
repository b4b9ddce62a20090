"""The strain gauge's link torque for the rigid drive: an integrating
converter over the sample period.

τ_joint = mean(τ_motor − τ_fric) over the last ``window_steps`` plant steps
− I_r (q̇_now − q̇_start) / (n h), so a reading does not depend on the plant
step (the compliant drive's gauge reads the transmission torque instead).
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector

from exo_drake.dynamics.leaf_system import ExoLeafSystem


class RigidGaugeWindow(ExoLeafSystem):
    """Mean link-side torque of the rigid drive over the last n plant steps.

    .. pydrake_system::

        name: RigidGaugeWindow
        input_ports:
        - motor_torque_applied
        - friction_torque
        - plant_state
        output_ports:
        - joint_torque_link

    Input ports:
        motor_torque_applied (4), friction_torque (4): the drive's
            outputs (drive.make_drive; τ_fric along the motion).
        plant_state (nq + nv).
    Output port:
        joint_torque_link (4): mean τ_motor − τ_fric − I_r q̈ [Nm],
            [LH, LK, RH, RK].

    ``velocity_indices``: plant velocities of the four joints;
    ``reflected_inertia``: I_r [kg m²] (0 for no-drive).
    """

    def __init__(self, *, nq: int, nv: int, velocity_indices,
                 reflected_inertia: float, time_step: float,
                 window_steps: int = 1):
        super().__init__()
        if int(window_steps) < 1:
            raise ValueError(f"window_steps: must be >= 1, got {window_steps!r}")
        self._n, self._h = int(window_steps), float(time_step)
        self._ir = float(reflected_inertia)
        self._xi = nq + np.asarray(velocity_indices, int)
        self._in_u = self.DeclareVectorInputPort("motor_torque_applied", 4)
        self._in_f = self.DeclareVectorInputPort("friction_torque", 4)
        self._in_x = self.DeclareVectorInputPort("plant_state", nq + nv)
        # Ring of the last n steps: [count, n x (τ_motor − τ_fric), n x q̇ at
        # the start of each step], oldest first.
        self._ring = self.DeclareDiscreteState(1 + 8 * self._n)
        self.DeclareVectorOutputPort(
            "joint_torque_link", 4, self._calc,
            {self.discrete_state_ticket(self._ring), self._in_x.ticket()})
        # An *unrestricted* update, like the discrete MultibodyPlant's own
        # step: all unrestricted updates of an event read the same pre-step
        # context, so this records exactly the torques the plant applies in
        # its step (a discrete update would run after the plant's step).
        self.DeclarePeriodicUnrestrictedUpdateEvent(time_step, 0.0,
                                                    self._record)

    def _parts(self, context):
        r = context.get_discrete_state(self._ring).get_value()
        n = self._n
        count = min(int(r[0]), n)
        net = r[1:1 + 4 * n].reshape(n, 4)[n - count:]
        qdot0 = r[1 + 4 * n:].reshape(n, 4)[n - count:]
        return count, net, qdot0

    def _calc(self, context, out: BasicVector):
        count, net, qdot0 = self._parts(context)
        if not count:
            out.set_value(np.zeros(4))
            return
        qdot = self._in_x.Eval(context)[self._xi]
        acc = (qdot - qdot0[0]) / (count * self._h)
        out.set_value(net.mean(axis=0) - self._ir * acc)

    def _record(self, context, state):
        net = self._in_u.Eval(context) - self._in_f.Eval(context)
        r = context.get_discrete_state(self._ring).get_value()
        n = self._n
        new = np.empty_like(r)
        new[0] = min(r[0] + 1.0, float(n))
        new[1:1 + 4 * (n - 1)] = r[5:1 + 4 * n]
        new[1 + 4 * (n - 1):1 + 4 * n] = net
        v0 = 1 + 4 * n
        new[v0:v0 + 4 * (n - 1)] = r[v0 + 4:]
        new[v0 + 4 * (n - 1):] = self._in_x.Eval(context)[self._xi]
        state.get_mutable_discrete_state().set_value(int(self._ring), new)
