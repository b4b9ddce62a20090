"""Simulated X2 sensors, each a LeafSystem that samples its inputs every
control period (a zero-order hold: discrete state updated at
t = k·period − offset and at initialization, outputs = state, so no direct
feedthrough) and adds what the real sensor adds. Output port names are
exactly ``exo_drake.ports.SENSOR_PORTS``.

Timing (``offset``; the station passes half a plant step). Drake runs all
discrete updates of one instant on the same pre-update context, so a
sensor sampled at the controller's tick t_k would be read by the
controller only at t_{k+1}: with the command's own zero-order hold that is
a two-tick (6 ms) loop delay, one more than the hardware's read -> compute
-> send tick. Sampling between the plant's steps, half a step before the
tick (t_k − h/2), gives the controller at t_k the state after the plant's
step at t_k − h, which already shows the command of the previous tick: a
one-tick loop (docs/architecture.md, "Closed-loop stability"). Not at a
plant step itself: the discrete plant steps in an unrestricted update,
which Drake runs before the discrete updates of the same instant, but
t_k − h computed as offset + k·period and the plant's own step time
m·h differ by one rounding in a fraction of the ticks that changes with
the exponent of t (none below 64 s, half of them from 64 to 128 s, none
from 256 to 512 s), and each such tick read the state one step older: the
loop's delay, and with it the swing command's 35 Hz ripple, changed at
64, 128, 256 and 512 s of every long run. (The rigid drive's gauge window
-- the plant steps since the previous sample -- starts with the step at
the previous tick, which Drake's discrete plant still runs with the
command before it, so at the 1.5 ms default that reading is half the new
command's step and half the previous one's.)

Noise is Gaussian and reproducible: sample k of channel c uses
``numpy.random.default_rng([seed, c, k])``, so the same scenario seed gives
the same noise whatever the context or the order of evaluation.

* :class:`JointEncoders` -- exo hip/knee angles and rates (exact).
* :class:`StrainGauges` -- link-side joint torque (drive.py): the
  transmission torque of the compliant drive (a plant state), or, for the
  rigid drive, τ_motor − τ_fric − I_r q̈ averaged over the sample period
  (rigid_gauge.py); optional noise, then quantised to the resolution
  (0.3 Nm hip, 0.1 Nm knee, Section II-A).
* :class:`BackpackImu` -- θ0 and θ̇0 of the backpack with optional noise and
  a constant bias.
* :class:`GroundReactionSensor` -- per-foot GRF from :class:`ContactForces`:
  ``force_plate`` gives [Fx, Fz], ``insole`` gives [0, Fz] (vertical only,
  an FSR insole).
* :class:`ContactForces` (ground truth, not sampled) -- the ground's force
  on each side's footplate (what a force plate under the foot measures)
  and the shoe's wrench on the footplate (part of the interaction).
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
    if res.min() > 0:        # every channel quantised (the gauges): 3 ops
        return np.round(x / res) * res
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
    """The link-side joint-torque reading (Section II-A).

    Input port:
        joint_torque_link (4): the true torque in the gauged link section
            [Nm] -- the transmission torque of the compliant drive
            (exo_plant.transmission_torque_matrix), or the rigid drive's
            window mean (rigid_gauge.py).
    Output port:
        joint_torque_measured (4): the sample, with optional noise, then
            quantised to the resolution [Nm].
    """

    def __init__(self, params: ExoParams, *, period: float,
                 noise_std: float = 0.0, quantise_readings: bool = True,
                 seed: int = 0, offset: float = 0.0):
        super().__init__(period, {"joint_torque_measured": 4}, offset=offset)
        s = params.sensors
        self._res = np.array([s.torque_resolution_hip, s.torque_resolution_knee,
                              s.torque_resolution_hip, s.torque_resolution_knee])
        if not quantise_readings:
            self._res = np.zeros(4)
        self._std, self._seed = float(noise_std), int(seed)
        self._quantise = bool(np.any(self._res > 0))
        self._in_tau = self.DeclareVectorInputPort("joint_torque_link", 4)

    def measure(self, context):
        tau = self._in_tau.Eval(context)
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
    """Ground reaction and shoe-footplate wrench on each side, from the
    plant's ContactResults.

    Input ports:
        contact_results (abstract ContactResults).
    Output ports:
        grf_true (4): [F_left_x, F_left_z, F_right_x, F_right_z] [N], the
            ground's force on that side's feet (the exo's footplate; the
            person's shoe touches only the plate) -- what a force plate
            under the foot measures.
        shoe_wrench (6): per side [Fx, Fz, My] the shoe applies to the exo's
            footplate: world x/z force [N] and moment about the world
            origin, about -y (the planar sign of every wrench here) [N m].
    """

    def __init__(self, plant, *, left_bodies, right_bodies,
                 plates=None, shoes=None):
        super().__init__()
        self._side = {}
        for b in left_bodies:
            self._side[int(b.index())] = 0
        for b in right_bodies:
            self._side[int(b.index())] = 1
        self._world = int(plant.world_body().index())
        # (plate body, shoe body) index -> side
        self._plate = {int(b.index()): k for k, b in enumerate(plates or ())}
        self._shoe = {int(b.index()): k for k, b in enumerate(shoes or ())}
        self._in_res = self.DeclareAbstractInputPort(
            "contact_results", AbstractValue.Make(ContactResults()))
        self.DeclareVectorOutputPort("grf_true", 4, self._calc)
        self.DeclareVectorOutputPort("shoe_wrench", 6, self._calc_shoe)
        self._memo_t, self._memo = None, None

    def _totals(self, context):
        t = context.get_time()
        if t != self._memo_t:
            self._memo, self._memo_t = self.total(context), t
        return self._memo

    def _calc(self, context, out: BasicVector):
        out.set_value(self._totals(context)[0])

    def _calc_shoe(self, context, out: BasicVector):
        out.set_value(self._totals(context)[1])

    def total(self, context) -> tuple[np.ndarray, np.ndarray]:
        """([FLx, FLz, FRx, FRz], shoe wrench (6)) from the contact results."""
        res = self._in_res.Eval(context)
        f = [0.0, 0.0, 0.0, 0.0]
        w = [0.0] * 6
        side, world = self._side, self._world
        plate, shoe = self._plate, self._shoe
        for i in range(res.num_point_pair_contacts()):
            info = res.point_pair_contact_info(i)
            a, b = int(info.bodyA_index()), int(info.bodyB_index())
            if a == world and b in side:
                k, sign = 2 * side[b], 1.0
            elif b == world and a in side:
                k, sign = 2 * side[a], -1.0
            else:
                # Shoe on plate: the force on the plate (body A or B).
                if a in plate and b in shoe:
                    k, sign = 3 * plate[a], -1.0
                elif b in plate and a in shoe:
                    k, sign = 3 * plate[b], 1.0
                else:
                    continue
                fx, _, fz = info.contact_force().tolist()   # on body B
                px, _, pz = info.contact_point().tolist()
                fx, fz = sign * fx, sign * fz
                w[k] += fx
                w[k + 1] += fz
                # Moment about -y of f at p: -(p x f)_y = px fz - pz fx.
                w[k + 2] += px * fz - pz * fx
                continue
            fx, _, fz = info.contact_force().tolist()   # on body B
            f[k] += sign * fx
            f[k + 1] += sign * fz
        return np.array(f), np.array(w)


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
