"""Simulated X2 sensors: one LeafSystem, :class:`SensorSampler`, samples
every sensor each control period into one zero-order hold (``SENSOR_PORTS``
in order, then the load cells' ports when the scenario has them; the
station splits it with a C++ ``Demultiplexer``).

Samples at t_k − ``offset`` (the station passes half a plant step): the
controller at t_k reads the state after the plant's step at t_k − h, a
one-tick loop; never at a plant step itself, whose rounding against
k·period changes with the exponent of t. Or (``at_tick``, where every tick
is a plant step as a double, station.sensors_at_tick) at t_k itself, as an
unrestricted update beside the plant's step: it reads the context before
that step, the same state, with no simulator step of its own; a publish at
t_k then sees the previous tick's sample (docs/architecture.md, "Sensors at
the tick"). Encoders: the drive coordinates,
exact. Gauges: the transmission torque (compliant) or the rigid drive's
window mean (rigid_gauge.py), noise, quantised to 0.3 / 0.1 Nm (Section
II-A). IMU: θ0, θ̇0 with noise and a bias. Force plates: per-foot [Fx, Fz]
from the contact results (station/contact_totals.py; ``insole``: [0,
Fz]). Load cells (optional, station/load_cells.py): the shoe's force on each footplate with a load
cell's errors. Noise reproducible per (seed, channel, sample block of
``NOISE_BLOCK``); the ground truth sampled in the same update. Timing in
full: docs/architecture.md, "Closed-loop stability"; speed:
docs/performance.md.
"""

from __future__ import annotations

import numpy as np

from exo_drake.dynamics.leaf_system import ExoLeafSystem
from exo_drake.dynamics.jit import B1, C1, I1, R1, U1, core, kernel
from exo_drake.config.params import ExoParams
from exo_drake.ports import SENSOR_PORTS, block_slices
from exo_drake.station.contact_totals import (ContactTotals,
                                              contact_totals_core)
from exo_drake.station.cuffs import CuffGroundTruth
from exo_drake.station.truth_kernels import (PACKED_CONSTANTS, TRUTH_PORTS,
                                             TRUTH_SIZE, packed_truth_core)
from exo_drake.station.load_cells import LoadCellModel, load_cell_reading
from exo_drake.config.scenario import SensorOptions

CH_TORQUE, CH_PITCH, CH_RATE, CH_GRF, CH_BIAS = 1, 2, 3, 4, 5
CH_LOAD_CELL = 6
# The strap's [F_x, F_z] of each foot in the truth's cuff_wrench (21: per
# cuff of CUFF_NAMES [F_x, F_z, M]): left_foot_strap 3, right_foot_strap 6.
_STRAP = np.array([9, 10, 18, 19])


NOISE_BLOCK = 1024   # samples of a channel drawn together


def noise_block(seed: int, channel: int, block: int, n: int) -> np.ndarray:
    """N(0, 1) samples (NOISE_BLOCK, n) of block ``block`` of a channel:
    samples k = block·NOISE_BLOCK ... (block + 1)·NOISE_BLOCK − 1."""
    return np.random.default_rng([seed, channel, block]).standard_normal(
        (NOISE_BLOCK, n))


def gaussian(seed: int, channel: int, k: int, n: int) -> np.ndarray:
    """Reproducible N(0, 1) samples (n) for sample index k of a channel."""
    k = max(int(k), 0)
    return noise_block(seed, channel, k // NOISE_BLOCK, n)[k % NOISE_BLOCK]


class _Noise:
    """:func:`gaussian` of one channel, its current block kept (one
    generator per NOISE_BLOCK samples instead of one per sample, ~20 µs)."""

    def __init__(self, seed: int, channel: int, n: int):
        self._seed, self._channel, self._n = int(seed), int(channel), int(n)
        self._block, self._values = -1, None

    def __call__(self, k: int) -> np.ndarray:
        k = max(int(k), 0)
        b = k // NOISE_BLOCK
        if b != self._block:
            self._values = noise_block(self._seed, self._channel, b, self._n)
            self._block = b
        return self._values[k % NOISE_BLOCK]


@core
def _quantise_core(x, res):
    """:func:`quantise` (ties to even, as ``numpy.round``)."""
    out = np.empty(x.shape[0])
    for i in range(x.shape[0]):
        out[i] = np.round(x[i] / res[i]) * res[i] if res[i] > 0 else x[i]
    return out


def quantise(x: np.ndarray, resolution: np.ndarray) -> np.ndarray:
    """Round to the nearest multiple of the resolution (0 = no rounding)."""
    return _quantise_core(np.asarray(x, float),
                          np.broadcast_to(np.asarray(resolution, float),
                                          np.shape(x)).copy())


_T = block_slices(TRUTH_PORTS.items())

# The sampler's state: the SENSOR_PORTS in their order, one vector.
SAMPLE_SLICES = block_slices(SENSOR_PORTS.items())
SAMPLE_SIZE = sum(SENSOR_PORTS.values())
GRF_SLICE = slice(SAMPLE_SLICES["grf_left"].start,
                  SAMPLE_SLICES["grf_right"].stop)   # both force plates

# Offsets of the sample's blocks, for the kernel.
_ENC0, _TAU0, _IMU0, _GRF0 = (SAMPLE_SLICES[n].start for n in (
    "joint_position", "joint_torque_measured", "backpack_pitch", "grf_left"))


@core
def _measure_core(x, tau, grf, noise, enc, imu, res, bias, insole):
    """:meth:`SensorSampler.measure`'s sample from the plant state ``x``,
    the link torque ``tau`` (4) and the true GRF (4), with ``noise`` (10:
    torque 4, pitch, rate, GRF 4; already scaled by the channels' σ, zero
    where off) added: encoders x[enc] (8), gauges quantised to ``res``,
    IMU x[imu] + bias, force plates (only Fz with ``insole``)."""
    out = np.empty(SAMPLE_SIZE)
    for i in range(enc.shape[0]):
        out[_ENC0 + i] = x[enc[i]]
    t = np.empty(4)
    for i in range(4):
        t[i] = tau[i] + noise[i]
    t = _quantise_core(t, res)
    for i in range(4):
        out[_TAU0 + i] = t[i]
    for i in range(2):
        out[_IMU0 + i] = x[imu[i]] + bias[i] + noise[4 + i]
    for i in range(4):
        f = grf[i] + noise[6 + i]
        out[_GRF0 + i] = 0.0 if insole and i % 2 == 0 else f
    return out


_measure_kernel = kernel(C1(R1, R1, R1, R1, I1, I1, R1, R1, B1))(
    _measure_core)


# The message's bytes and name table, measure's arguments but the GRF (the
# kernel sums it), the packed truth's constants.
@kernel(C1(U1, U1, I1, I1, R1, R1, R1, I1, I1, R1, R1, B1, *PACKED_CONSTANTS))
def _sample_kernel(buf, names, starts, codes, x, tau, noise, enc, imu, res,
                   bias, insole, gather, side, level, point, joint_off,
                   person_off, gains):
    """One update's sample and its ground truth, [samples (SAMPLE_SIZE),
    truth (TRUTH_SIZE)], in one call: the contact sums of the serialized
    contact message ``buf`` with its name table (contact_totals), the
    sensors (:func:`_measure_core`) and the packed truth
    (``truth_kernels.packed_truth_core``, its constants after ``insole``)."""
    grf, shoe = contact_totals_core(buf, names, starts, codes)
    out = np.empty(SAMPLE_SIZE + TRUTH_SIZE)
    out[:SAMPLE_SIZE] = _measure_core(x, tau, grf, noise, enc, imu, res,
                                      bias, insole)
    out[SAMPLE_SIZE:] = packed_truth_core(x, grf, shoe, gather, side, level,
                                          point, joint_off, person_off, gains)
    return out


class SensorSampler(ExoLeafSystem):
    """The X2's sensors, sampled together (module doc).

    Input ports:
        plant_state (nq + nv);
        joint_torque_link (4): the true torque in the gauged link section
            [Nm] -- the transmission torque of the compliant drive
            (exo_plant.transmission_torque_matrix), or the rigid drive's
            window mean (rigid_gauge.py);
        contact_message (abstract ``lcmt_contact_results_for_viz``): the
            plant's contact results as a ``ContactResultsToLcmSystem``
            writes them (station/contact_totals.py).
    Output ports:
        samples (SAMPLE_SIZE): the ``SENSOR_PORTS`` in their order
            (``SAMPLE_SLICES``), the station splits it into the named ports;
        truth (with ``truth``, cuffs.TRUTH_SIZE): the ground truth
            (cuffs.CuffGroundTruth.packed) of the same sample: the state
            and contact results the sensors read, summed once.

    One periodic update at t = k·period − offset (first at period − offset)
    and one at initialization; outputs = state (no direct feedthrough).
    With ``at_tick`` (offset 0) the periodic update is an unrestricted
    update at t = k·period from k = 1 (the one at t = 0 keeps the
    initialization's sample): Drake runs the unrestricted updates of an
    instant, the plant's step among them, on the context before any of
    them, and the discrete updates (the controller's tick) after, so the
    tick reads the sample of the state the plant's step starts from.
    With the station's offset (half a plant step) a sample shows the state
    after the plant's step one step before the tick, which is also the
    state a log at the tick reads (Drake publishes at the end of a step,
    before the updates of that instant): the logged ground truth is the
    truth of the state the controller's sensors saw.
    The force plates are not sampled at initialization: before the plant's
    first step its (sampled) contact results are empty, so they would read
    0 N at t = 0 and the gait state machine would start in flight and hold
    it for its 150 ms debounce. Their entries keep the state's value, which
    the station's ``set_initial_state`` sets to the static load of the
    initial posture (:meth:`Station.initial_grf`).
    """

    def __init__(self, params: ExoParams, contact: ContactTotals, *,
                 period: float, nq: int, nv: int, position_indices,
                 velocity_indices, pitch_index: int, rate_index: int,
                 options: SensorOptions | None = None, seed: int = 0,
                 offset: float = 0.0, truth: CuffGroundTruth | None = None,
                 load_cells: LoadCellModel | None = None,
                 at_tick: bool = False):
        super().__init__()
        options = SensorOptions() if options is None else options
        if options.grf_mode not in ("force_plate", "insole"):
            raise ValueError("sensors.grf_mode: must be 'force_plate' or "
                             f"'insole', got {options.grf_mode!r}")
        if at_tick and offset != 0.0:
            raise ValueError("sensors: a sampler at the tick has offset 0, "
                             f"got {offset!r}")
        self._period, self._offset = float(period), float(offset)
        self.at_tick = bool(at_tick)
        self._contact = contact
        self._opt = options
        s = params.sensors
        res = np.array([s.torque_resolution_hip, s.torque_resolution_knee,
                        s.torque_resolution_hip, s.torque_resolution_knee])
        self._res = res if options.torque_quantise else np.zeros(4)
        self._noisy = (options.torque_noise_std > 0
                       or options.imu_pitch_noise_std > 0
                       or options.imu_rate_noise_std > 0
                       or options.grf_noise_std > 0)
        self._no_noise = np.zeros(10)
        self._measure = _measure_kernel.entry()
        self._sample_kernel = _sample_kernel.entry()
        self._table = contact.table()
        self._truth_constants = (truth.constants() if truth is not None
                                 else ())
        self._noise = {c: _Noise(seed, c, n) for c, n in (
            (CH_TORQUE, 4), (CH_PITCH, 1), (CH_RATE, 1), (CH_GRF, 4))}
        # State entries read off the plant state, in sample order:
        # encoders (positions, rates), then IMU pitch and rate.
        xq = np.asarray(position_indices, int)
        xv = nq + np.asarray(velocity_indices, int)
        self._enc = np.concatenate([xq, xv])
        self._imu = np.array([pitch_index, nq + rate_index], int)
        self._imu_bias = np.array([options.imu_pitch_bias,
                                   options.imu_rate_bias])
        self._insole = options.grf_mode == "insole"
        self._in_x = self.DeclareVectorInputPort("plant_state", nq + nv)
        self._in_tau = self.DeclareVectorInputPort("joint_torque_link", 4)
        self._in_msg = self.DeclareAbstractInputPort(
            "contact_message", contact.message_model())
        self._state = self.DeclareDiscreteState(SAMPLE_SIZE)
        self.DeclareStateOutputPort("samples", self._state)
        self._truth = truth
        if truth is not None:
            self._truth_state = self.DeclareDiscreteState(truth.size)
            self.DeclareStateOutputPort("truth", self._truth_state)
        self._cells = load_cells
        self._cells_present = load_cells is not None and load_cells.present
        if load_cells is not None:
            if truth is None:
                raise ValueError("load cells: the sampler needs the ground "
                                 "truth's strap forces")
            self._cell_reading = load_cell_reading.entry()
            self._cell_noise = _Noise(seed, CH_LOAD_CELL, 4)
            self._cell_state = self.DeclareDiscreteState(
                np.full(4, np.nan) if not load_cells.present else np.zeros(4))
            self.DeclareStateOutputPort("load_cells", self._cell_state)
        if self.at_tick:
            self.DeclarePeriodicUnrestrictedUpdateEvent(self._period, 0.0,
                                                        self._at_tick)
        else:
            first = (self._period - self._offset) % self._period
            self.DeclarePeriodicDiscreteUpdateEvent(self._period, first,
                                                    self._periodic)
        self.DeclareInitializationDiscreteUpdateEvent(self._initial)

    def _k(self, context) -> int:
        """Index of the control tick this sample is read by."""
        return int(round((context.get_time() + self._offset) / self._period))

    def _periodic(self, context, discrete_state):
        self._sample(context, discrete_state, None)

    def _at_tick(self, context, state):
        if self._k(context) > 0:   # t = 0: the initialization's sample
            self._sample(context, state.get_mutable_discrete_state(), None)

    def sample_now(self, context):
        """The discrete state this sampler holds once its update at the
        context's time has run (a copy; the context is left alone): at a
        sampling instant, before that update, what the update will store."""
        values = context.get_discrete_state().Clone()
        if self.at_tick and self._k(context) == 0:
            return values
        self._sample(context, values, None)
        return values

    def _initial(self, context, discrete_state):
        held = context.get_discrete_state(self._state).value()[GRF_SLICE].copy()
        self._sample(context, discrete_state, held)

    def _sample(self, context, discrete_state, held) -> None:
        x = self._in_x.Eval(context)
        message = self._in_msg.EvalAbstract(context)
        if self._truth is None:
            out = self.measure(context, self._contact(message)[0], x)
        else:   # sensors and truth in one kernel call
            both = self._sample_kernel(
                self._contact.serialize(message), *self._table, x,
                self._in_tau.Eval(context), self._noise_now(context),
                self._enc, self._imu, self._res, self._imu_bias,
                self._insole, *self._truth_constants)
            out, truth = both[:SAMPLE_SIZE], both[SAMPLE_SIZE:]
        if held is not None:
            out[GRF_SLICE] = held
        discrete_state.set_value(self._state, out)
        if self._truth is not None:
            discrete_state.set_value(self._truth_state, truth)
            # The load cells, like the plates, keep the state's value at
            # initialization (the static load, Station.set_initial_state);
            # absent ones keep their NaN state (load_cell_core's reading).
            if self._cells_present and held is None:
                wrench = truth[_T["cuff_wrench"]]
                discrete_state.set_value(self._cell_state, self._cell_reading(
                    self._cells, truth[_T["shoe_wrench"]], wrench[_STRAP],
                    self._cell_noise(self._k(context))))

    def measure(self, context, grf: np.ndarray,
                x: np.ndarray | None = None) -> np.ndarray:
        """One sample of every sensor; ``grf`` the true ground forces (4),
        ``x`` the plant state (None: the input's)."""
        if x is None:
            x = self._in_x.Eval(context)
        return self._measure(x, self._in_tau.Eval(context),
                             np.asarray(grf, float), self._noise_now(context),
                             self._enc, self._imu, self._res, self._imu_bias,
                             self._insole)

    def _noise_now(self, context) -> np.ndarray:
        """The sample's noise (10: torque 4, pitch, rate, GRF 4), scaled by
        the channels' σ (zero where off)."""
        if not self._noisy:
            return self._no_noise
        o, noise = self._opt, self._noise
        k = self._k(context)
        n = np.zeros(10)
        if o.torque_noise_std > 0:
            n[0:4] = o.torque_noise_std * noise[CH_TORQUE](k)
        if o.imu_pitch_noise_std > 0:
            n[4] = o.imu_pitch_noise_std * noise[CH_PITCH](k)[0]
        if o.imu_rate_noise_std > 0:
            n[5] = o.imu_rate_noise_std * noise[CH_RATE](k)[0]
        if o.grf_noise_std > 0:
            n[6:10] = o.grf_noise_std * noise[CH_GRF](k)
        return n
