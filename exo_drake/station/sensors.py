"""Simulated X2 sensors, each a LeafSystem that samples its inputs every
control period (a zero-order hold: discrete state updated at t = k·period
and at initialization, outputs = state, so no direct feedthrough) and
adds what the real sensor adds. Output port names are exactly
``exo_drake.ports.SENSOR_PORTS``.

Noise is Gaussian and reproducible: sample k of channel c uses
``numpy.random.default_rng([seed, c, k])``, so the same scenario seed gives
the same noise whatever the context or the order of evaluation.

* :class:`JointEncoders` -- exo hip/knee angles and rates (exact).
* :class:`StrainGauges` -- link-side joint torque (drive.py):
  ``τ_joint = τ_motor − τ_fric − I_r q̈`` from the values applied during the
  last plant step and the plant's sampled acceleration; optional noise,
  then quantised to the resolution (0.3 Nm hip, 0.1 Nm knee, Section II-A).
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
    """Base: discrete state groups sampled at ``period`` and at init."""

    def __init__(self, period: float, sizes: dict[str, int]):
        super().__init__()
        self._period = float(period)
        self._groups = {}
        for name, n in sizes.items():
            idx = self.DeclareDiscreteState(n)
            self._groups[name] = idx
            self.DeclareStateOutputPort(name, idx)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)
        self.DeclareInitializationDiscreteUpdateEvent(self._update)

    def _k(self, context) -> int:
        return int(round(context.get_time() / self._period))

    def _update(self, context, discrete_state):
        values = self.measure(context)
        for name, idx in self._groups.items():
            discrete_state.get_mutable_vector(idx).SetFromVector(values[name])

    def measure(self, context) -> dict[str, np.ndarray]:
        raise NotImplementedError


class JointEncoders(_Sampled):
    """Input plant_state; outputs joint_position (4), joint_velocity (4)."""

    def __init__(self, *, period: float, nq: int, nv: int,
                 position_indices, velocity_indices):
        super().__init__(period, {"joint_position": 4, "joint_velocity": 4})
        self._nq = nq
        self._qi = np.asarray(position_indices, int)
        self._vi = np.asarray(velocity_indices, int)
        self.DeclareVectorInputPort("plant_state", nq + nv)

    def measure(self, context):
        x = self.get_input_port(0).Eval(context)
        return {"joint_position": x[self._qi],
                "joint_velocity": x[self._nq + self._vi]}


class StrainGauges(_Sampled):
    """Link-side joint torque τ_joint = τ_motor − τ_fric − I_r q̈.

    Input ports:
        applied_last_step (8): [τ_motor, τ_fric] of the last plant step
            (DriveModel).
        generalized_acceleration (nv): the plant's sampled v̇ (that step).
    Output ports:
        joint_torque_measured (4): noisy, quantised reading [Nm].
    """

    def __init__(self, params: ExoParams, *, period: float, nv: int,
                 velocity_indices, reflected_inertia: float,
                 noise_std: float = 0.0, quantise_readings: bool = True,
                 seed: int = 0):
        super().__init__(period, {"joint_torque_measured": 4})
        s = params.sensors
        self._res = np.array([s.torque_resolution_hip, s.torque_resolution_knee,
                              s.torque_resolution_hip, s.torque_resolution_knee])
        if not quantise_readings:
            self._res = np.zeros(4)
        self._vi = np.asarray(velocity_indices, int)
        self._ir = float(reflected_inertia)
        self._std, self._seed = float(noise_std), int(seed)
        self.DeclareVectorInputPort("applied_last_step", 8)
        self.DeclareVectorInputPort("generalized_acceleration", nv)
        self.DeclareVectorOutputPort("joint_torque_link", 4, self._calc_true,
                                     {self.all_input_ports_ticket()})

    def link_torque(self, context) -> np.ndarray:
        a = self.get_input_port(0).Eval(context)
        vdot = self.get_input_port(1).Eval(context)[self._vi]
        return a[:4] - a[4:] - self._ir * vdot

    def _calc_true(self, context, out: BasicVector):
        out.SetFromVector(self.link_torque(context))

    def measure(self, context):
        tau = self.link_torque(context)
        if self._std > 0:
            tau = tau + self._std * gaussian(self._seed, CH_TORQUE,
                                             self._k(context), 4)
        return {"joint_torque_measured": quantise(tau, self._res)}


class BackpackImu(_Sampled):
    """Backpack pitch θ0 and rate from the plant state, + noise and bias."""

    def __init__(self, *, period: float, nq: int, nv: int, pitch_index: int,
                 rate_index: int, pitch_noise_std: float = 0.0,
                 rate_noise_std: float = 0.0, pitch_bias: float = 0.0,
                 rate_bias: float = 0.0, seed: int = 0):
        super().__init__(period, {"backpack_pitch": 1, "backpack_rate": 1})
        self._nq, self._qi, self._vi = nq, int(pitch_index), int(rate_index)
        self._std = (float(pitch_noise_std), float(rate_noise_std))
        self._bias = (float(pitch_bias), float(rate_bias))
        self._seed = int(seed)
        self.DeclareVectorInputPort("plant_state", nq + nv)

    def measure(self, context):
        x = self.get_input_port(0).Eval(context)
        k = self._k(context)
        pitch = x[self._qi] + self._bias[0]
        rate = x[self._nq + self._vi] + self._bias[1]
        if self._std[0] > 0:
            pitch += self._std[0] * gaussian(self._seed, CH_PITCH, k, 1)[0]
        if self._std[1] > 0:
            rate += self._std[1] * gaussian(self._seed, CH_RATE, k, 1)[0]
        return {"backpack_pitch": [pitch], "backpack_rate": [rate]}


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
        self.DeclareAbstractInputPort("contact_results",
                                      AbstractValue.Make(ContactResults()))
        self.DeclareVectorOutputPort("grf_true", 4, self._calc)
        self._memo_t, self._memo = None, None

    def _calc(self, context, out: BasicVector):
        t = context.get_time()
        if t != self._memo_t:
            self._memo, self._memo_t = self.total(context), t
        out.SetFromVector(self._memo)

    def total(self, context) -> np.ndarray:
        """[FLx, FLz, FRx, FRz] from the contact results."""
        res = self.get_input_port(0).Eval(context)
        f = np.zeros((2, 3))
        for i in range(res.num_point_pair_contacts()):
            info = res.point_pair_contact_info(i)
            a, b = int(info.bodyA_index()), int(info.bodyB_index())
            force_on_b = info.contact_force()
            if b in self._side and a == self._world:
                f[self._side[b]] += force_on_b
            elif a in self._side and b == self._world:
                f[self._side[a]] -= force_on_b
        return f[:, [0, 2]].reshape(-1)


class GroundReactionSensor(_Sampled):
    """Force plates ([Fx, Fz] per foot) or insoles ([0, Fz]), sampled.

    Input ports:
        grf_true (4) from :class:`ContactForces`.
    Output ports:
        grf_left (2), grf_right (2).
    """

    def __init__(self, *, period: float, mode: str = "force_plate",
                 noise_std: float = 0.0, seed: int = 0):
        if mode not in ("force_plate", "insole"):
            raise ValueError(f"mode: must be 'force_plate' or 'insole', got {mode!r}")
        super().__init__(period, {"grf_left": 2, "grf_right": 2})
        self._insole = mode == "insole"
        self._std, self._seed = float(noise_std), int(seed)
        self.DeclareVectorInputPort("grf_true", 4)

    def measure(self, context):
        f = np.array(self.get_input_port(0).Eval(context), float)
        if self._std > 0:
            f = f + self._std * gaussian(self._seed, CH_GRF, self._k(context), 4)
        if self._insole:
            f[[0, 2]] = 0.0
        return {"grf_left": f[:2], "grf_right": f[2:]}
