"""Simulated X2 sensors, each a LeafSystem that samples its inputs every
control period (a zero-order hold: discrete state updated at
t = k·period − offset and at initialization, outputs = state, so no direct
feedthrough) and adds what the real sensor adds. Output port names are
exactly ``exo_drake.ports.SENSOR_PORTS``.

Timing (``offset``; the station passes one plant step). Drake runs all
discrete updates of one instant on the same pre-update context, so a
sensor sampled at the controller's tick t_k would be read by the
controller only at t_{k+1}: with the command's own zero-order hold that is
a two-tick (6 ms) loop delay, one more than the hardware's read -> compute
-> send tick. Sampling one plant step before the tick (t_k − h) gives the
controller at t_k readings one step old that already show the command of
the previous tick: a one-tick loop (docs/architecture.md, "Closed-loop
stability"). The strain gauge's window (the plant steps since the previous
sample) starts with the step at the previous tick, which Drake's discrete
plant still runs with the command before it, so at the 1.5 ms default the
reading is half the new command's step and half the previous one's.

Noise is Gaussian and reproducible: sample k of channel c uses
``numpy.random.default_rng([seed, c, k])``, so the same scenario seed gives
the same noise whatever the context or the order of evaluation.

* :class:`JointEncoders` -- exo hip/knee angles and rates (exact).
* :class:`StrainGauges` -- link-side joint torque (drive.py):
  ``τ_joint = τ_motor − τ_fric − I_r q̈`` averaged over the sample period
  (the drive's ``applied_window`` and ``acceleration_window``: an
  integrating converter: a sample averages the plant-step-scale content
  of I_r q̈ -- heel-strike impacts, joint stops -- over its period instead
  of picking one plant step of it, so the reading does not depend on the
  plant step);
  optional noise, then quantised to the resolution (0.3 Nm hip, 0.1 Nm
  knee, Section II-A).
* :class:`BackpackImu` -- θ0 and θ̇0 of the backpack with optional noise and
  a constant bias.
* :class:`GroundReactionSensor` -- per-foot GRF from :class:`ContactForces`:
  ``force_plate`` gives [Fx, Fz], ``insole`` gives [0, Fz] (vertical only,
  an FSR insole).
* :class:`ContactForces` (ground truth, not sampled) -- the ground's force
  on each side, summed over the person's foot and the exo's foot on that
  side (what a force plate under the foot measures).
"""

from __future__ import annotations

import numpy as np
from pydrake.multibody.plant import ContactResults
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import (BasicVector,
                                       LeafSystem)

from exo_drake.params import ExoParams

CH_TORQUE, CH_PITCH, CH_RATE, CH_GRF, CH_BIAS = 1, 2, 3, 4, 5


def gaussian(seed: int, channel: int, k: int, n: int) -> np.ndarray:
    """Reproducible N(0, 1) samples for sample index k of a channel."""
    return np.random.default_rng([seed, channel, max(int(k), 0)]).standard_normal(n)


def quantise(x: np.ndarray, resolution: np.ndarray) -> np.ndarray:
    """Round to the nearest multiple of the resolution (0 = no rounding)."""
    res = np.asarray(resolution, float)
    safe = np.where(res > 0, res, 1.0)
    return np.where(res > 0, np.round(x / safe) * safe, x)


class _Sampled(LeafSystem):
    """Base: discrete state groups sampled at ``period`` and at init.

    ``measure(context)`` returns the new values of the groups, in the order
    they were declared (one sequence per group)."""

    def __init__(self, period: float, sizes: dict[str, int], *,
                 offset: float = 0.0, sample_at_init: bool = True):
        super().__init__()
        self._period = float(period)
        self._offset = float(offset)
        self._groups = {}
        for name, n in sizes.items():
            idx = self.DeclareDiscreteState(n)
            self._groups[name] = idx
            self.DeclareStateOutputPort(name, idx)
        self._group_idx = tuple(int(i) for i in self._groups.values())
        # Samples at t = k·period − offset (first at period − offset).
        first = (self._period - self._offset) % self._period
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, first,
                                                self._update)
        if sample_at_init:
            self.DeclareInitializationDiscreteUpdateEvent(self._update)

    def _k(self, context) -> int:
        """Index of the control tick this sample is read by."""
        return int(round((context.get_time() + self._offset) / self._period))

    def _update(self, context, discrete_state):
        for idx, value in zip(self._group_idx, self.measure(context)):
            discrete_state.set_value(idx, value)

    def measure(self, context) -> tuple:
        raise NotImplementedError


class JointEncoders(_Sampled):
    """Input plant_state; outputs joint_position (4), joint_velocity (4)."""

    def __init__(self, *, period: float, nq: int, nv: int,
                 position_indices, velocity_indices, offset: float = 0.0):
        super().__init__(period, {"joint_position": 4, "joint_velocity": 4},
                         offset=offset)
        self._nq = nq
        self._qi = np.asarray(position_indices, int)
        self._vi = np.asarray(velocity_indices, int)
        self._xi = nq + self._vi
        self._in_x = self.DeclareVectorInputPort("plant_state", nq + nv)

    def measure(self, context):
        x = self._in_x.Eval(context)
        return x[self._qi], x[self._xi]


class StrainGauges(_Sampled):
    """Link-side joint torque τ_joint = τ_motor − τ_fric − I_r q̈.

    Input ports:
        applied_torques (8): [τ_motor, τ_fric] (DriveModel
            ``applied_window``: the mean over the sample period).
        generalized_acceleration (nv): q̈ over the same steps (DriveModel
            ``acceleration_window``; or the plant's sampled v̇ of one step).
    Output ports:
        joint_torque_measured (4): noisy, quantised reading [Nm].
    """

    def __init__(self, params: ExoParams, *, period: float, nv: int,
                 velocity_indices, reflected_inertia: float,
                 noise_std: float = 0.0, quantise_readings: bool = True,
                 seed: int = 0, offset: float = 0.0):
        super().__init__(period, {"joint_torque_measured": 4}, offset=offset)
        s = params.sensors
        self._res = np.array([s.torque_resolution_hip, s.torque_resolution_knee,
                              s.torque_resolution_hip, s.torque_resolution_knee])
        if not quantise_readings:
            self._res = np.zeros(4)
        self._vi = np.asarray(velocity_indices, int)
        self._ir = float(reflected_inertia)
        self._std, self._seed = float(noise_std), int(seed)
        self._quantise = bool(np.any(self._res > 0))
        self._in_a = self.DeclareVectorInputPort("applied_torques", 8)
        self._in_vdot = self.DeclareVectorInputPort("generalized_acceleration",
                                                    nv)
        self._out_link = self.DeclareVectorOutputPort(
            "joint_torque_link", 4, self._calc_true,
            {self.all_input_ports_ticket()})

    def link_torque(self, context) -> np.ndarray:
        a = self._in_a.Eval(context)
        vdot = self._in_vdot.Eval(context)[self._vi]
        return a[:4] - a[4:] - self._ir * vdot

    def _calc_true(self, context, out: BasicVector):
        out.set_value(self.link_torque(context))

    def measure(self, context):
        tau = self._out_link.Eval(context)   # cached: shared with the log
        if self._std > 0:
            tau = tau + self._std * gaussian(self._seed, CH_TORQUE,
                                             self._k(context), 4)
        return (quantise(tau, self._res) if self._quantise else tau,)


class BackpackImu(_Sampled):
    """Backpack pitch θ0 and rate from the plant state, + noise and bias."""

    def __init__(self, *, period: float, nq: int, nv: int, pitch_index: int,
                 rate_index: int, pitch_noise_std: float = 0.0,
                 rate_noise_std: float = 0.0, pitch_bias: float = 0.0,
                 rate_bias: float = 0.0, seed: int = 0, offset: float = 0.0):
        super().__init__(period, {"backpack_pitch": 1, "backpack_rate": 1},
                         offset=offset)
        self._nq, self._qi, self._vi = nq, int(pitch_index), int(rate_index)
        self._std = (float(pitch_noise_std), float(rate_noise_std))
        self._bias = (float(pitch_bias), float(rate_bias))
        self._seed = int(seed)
        self._xi = nq + self._vi
        self._in_x = self.DeclareVectorInputPort("plant_state", nq + nv)

    def measure(self, context):
        x = self._in_x.Eval(context)
        pitch = x[self._qi] + self._bias[0]
        rate = x[self._xi] + self._bias[1]
        if self._std[0] > 0:
            pitch += self._std[0] * gaussian(self._seed, CH_PITCH,
                                             self._k(context), 1)[0]
        if self._std[1] > 0:
            rate += self._std[1] * gaussian(self._seed, CH_RATE,
                                            self._k(context), 1)[0]
        return (pitch,), (rate,)


class ContactForces(LeafSystem):
    """Ground reaction on each side from the plant's ContactResults.

    Input ports:
        contact_results (abstract ContactResults).
    Output ports:
        grf_true (4): [F_left_x, F_left_z, F_right_x, F_right_z] [N], the
            ground's force on all foot bodies of that side (person + exo).
    """

    def __init__(self, plant, *, left_bodies, right_bodies):
        super().__init__()
        self._side = {}
        for b in left_bodies:
            self._side[int(b.index())] = 0
        for b in right_bodies:
            self._side[int(b.index())] = 1
        self._world = int(plant.world_body().index())
        self._in_res = self.DeclareAbstractInputPort(
            "contact_results", AbstractValue.Make(ContactResults()))
        self.DeclareVectorOutputPort("grf_true", 4, self._calc)
        self._memo_t, self._memo = None, None

    def _calc(self, context, out: BasicVector):
        t = context.get_time()
        if t != self._memo_t:
            self._memo, self._memo_t = self.total(context), t
        out.set_value(self._memo)

    def total(self, context) -> np.ndarray:
        """[FLx, FLz, FRx, FRz] from the contact results."""
        res = self._in_res.Eval(context)
        f = [0.0, 0.0, 0.0, 0.0]
        side, world = self._side, self._world
        for i in range(res.num_point_pair_contacts()):
            info = res.point_pair_contact_info(i)
            a, b = int(info.bodyA_index()), int(info.bodyB_index())
            if a == world and b in side:
                k, sign = 2 * side[b], 1.0
            elif b == world and a in side:
                k, sign = 2 * side[a], -1.0
            else:
                continue
            fx, _, fz = info.contact_force().tolist()   # on body B
            f[k] += sign * fx
            f[k + 1] += sign * fz
        return np.array(f)


class GroundReactionSensor(_Sampled):
    """Force plates ([Fx, Fz] per foot) or insoles ([0, Fz]), sampled.

    Input ports:
        grf_true (4) from :class:`ContactForces`.
    Output ports:
        grf_left (2), grf_right (2).

    No sample at initialization: before the plant's first step its
    (sampled) contact results are empty, so the plates would read 0 N at
    t = 0 and the gait state machine would start in flight and hold it for
    its 150 ms debounce. The state starts at zero; the station's
    ``set_initial_state`` writes the static load of the initial posture
    (:meth:`Station.initial_grf`).
    """

    def __init__(self, *, period: float, mode: str = "force_plate",
                 noise_std: float = 0.0, seed: int = 0, offset: float = 0.0):
        if mode not in ("force_plate", "insole"):
            raise ValueError(f"mode: must be 'force_plate' or 'insole', got {mode!r}")
        super().__init__(period, {"grf_left": 2, "grf_right": 2},
                         offset=offset, sample_at_init=False)
        self._insole = mode == "insole"
        self._std, self._seed = float(noise_std), int(seed)
        self._in_f = self.DeclareVectorInputPort("grf_true", 4)

    def measure(self, context):
        f = self._in_f.Eval(context)
        if self._std > 0:
            f = f + self._std * gaussian(self._seed, CH_GRF, self._k(context), 4)
        if self._insole:
            f[[0, 2]] = 0.0
        return f[:2], f[2:]
