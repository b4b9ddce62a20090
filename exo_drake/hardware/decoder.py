"""StatusDecoder: validate every ``exo_status`` LCM message and expose the
sensor ports of the simulated station (``exo_drake.ports.SENSOR_PORTS``).

At each tick the message on ``lcm_status`` (fixed by the LCM-driven loop) is
either no news (byte-identical) or checked:

1. **well-formed** (decoded, 4 joints, declared sizes, finite) else rejected:
   ``STATUS_INVALID``, zero torque, outputs held;
2. **in the stream** (:mod:`~exo_drake.hardware.stream`): ``OLD`` rejected, a
   ``JUMP`` held (``STATUS_RESYNC``) until ``resync_count`` consistent messages
   make a new stream;
3. **plausible** per element (``params.plausibility``; gauges also by rate):
   an implausible element is held (``SENSOR_INVALID`` / ``GRF_INVALID``), and
   stale after the watchdog timeout; a gauge on a leg at its joint stop is
   held fresh, without a fault.

``STATUS_STALE`` after ``timeout`` (3 periods) without an accepted message;
``DISABLED`` while ``enable`` is false; ``valid`` = 1 only when all is fresh
and enabled. Time is the Diagram's context time (the robot's clock). The
ranges and their reasons: docs/architecture.md, "Plausibility and
robot-side limits".
"""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector

from exo_drake.dynamics.leaf_system import ExoLeafSystem
from exo_drake.dynamics.jit import config_array
from exo_drake.control.blocks.estimate_conditioning import (joint_stop_bounds,
                                                            joints_at_stop)
from exo_drake.control.blocks.sensor_plausibility import (PlausibilityConfig,
                                                          check_sensors)
from exo_drake.hardware.lcmtypes import exo_status
from exo_drake.hardware.serializer import UndecodableMessage, message_key
from exo_drake.hardware.stream import Continuity, classify
from exo_drake.config.params import ExoParams, ParamError
from exo_drake.ports import LOAD_CELL_PORTS, SENSOR_PORTS, Fault

NUM_JOINTS = 4
RESYNC_COUNT = 3
_GRF = ("grf_left", "grf_right")


def _frozen(d: dict) -> dict:
    for v in d.values():
        v.setflags(write=False)
    return d


@dc.dataclass(frozen=True)
class DecoderState:
    """Everything the decoder remembers between ticks."""

    sensors: dict            # port name -> np.ndarray, last accepted values
    t_field: dict            # port name -> context time of each element's
    #                          last plausible reading (-inf: never)
    held: dict               # port name -> bool array: the last accepted
    #                          message's element was implausible (held)
    t_field_min: float = -math.inf   # min of t_field: the oldest element
    held_bits: int = 0               # SENSOR_INVALID / GRF_INVALID of held
    has_horizontal_grf: bool = True
    enable: bool = False
    # The last accepted message's load cells (LOAD_CELL_PORTS; NaN when it
    # had none): passed on as they are, checked by the controller that
    # takes them (control/blocks/sensor_plausibility.check_load_cells_core).
    load_cells: dict = dc.field(default_factory=lambda: _frozen(
        {n: np.full(k, np.nan) for n, k in LOAD_CELL_PORTS.items()}))
    sequence: int | None = None     # last accepted sequence
    utime: int | None = None        # last accepted utime [us]
    t_last_valid: float = -math.inf  # context time of the last acceptance
    last_key: object = None          # identity of the last message seen
    last_invalid: bool = False       # the latest new message was rejected
    resync: bool = False             # the latest new message was a jump
    candidate: tuple | None = None   # (sequence, utime, count) of a new stream
    stale: bool = True
    fault: int = int(Fault.STATUS_STALE)
    valid: bool = False
    num_accepted: int = 0
    num_rejected: int = 0
    num_jumps: int = 0               # jump messages held
    num_resyncs: int = 0             # new streams taken
    num_held: int = 0                # implausible elements held
    last_error: str = ""

    # Drake copies abstract state with copy.deepcopy (Value[object]); this
    # state is never mutated in place (frozen, read-only arrays, replaced
    # each tick), so sharing it is safe and saves ~0.4 ms per tick.
    def __copy__(self) -> "DecoderState":
        return self

    def __deepcopy__(self, memo) -> "DecoderState":
        return self


class StatusDecoder(ExoLeafSystem):
    """Validates ``exo_status`` messages; outputs the station's sensor ports.

    .. pydrake_system::

        name: StatusDecoder
        input_ports:
        - lcm_status
        output_ports:
        - joint_position
        - joint_velocity
        - joint_torque_measured
        - backpack_pitch
        - backpack_rate
        - grf_left
        - grf_right
        - load_cell_left
        - load_cell_right
        - enable
        - fault
        - valid
        - status_sequence
        - status_utime
        - has_horizontal_grf

    Input ``lcm_status`` (abstract): the received ``exo_status`` (or an
    ``UndecodableMessage``), fixed by the LCM-driven loop.
    Outputs: every port of ``SENSOR_PORTS`` (same names and sizes, last
    accepted values, zeros before the first), the ``LOAD_CELL_PORTS`` (the
    last accepted message's load cells, NaN when it had none:
    ``has_load_cells`` false; a non-finite reading NaN too), ``enable`` (1),
    ``fault`` (1, ``Fault`` bits as a float), ``valid`` (1),
    ``status_sequence`` (1) and ``status_utime`` (1, us) of the last
    accepted message, ``has_horizontal_grf`` (1).
    Periodic unrestricted update at ``params.control_period``.
    """

    def __init__(self, params: ExoParams, *, timeout: float | None = None,
                 resync_count: int = RESYNC_COUNT) -> None:
        super().__init__()
        period = params.control_period
        if timeout is None:
            timeout = 3.0 * period
        if not (isinstance(timeout, (int, float)) and math.isfinite(timeout)
                and period <= timeout <= 10.0):
            raise ParamError(
                f"timeout: must be in [control_period={period:g}, 10] s, "
                f"got {timeout}")
        if not (isinstance(resync_count, int) and 1 <= resync_count <= 1000):
            raise ParamError(f"resync_count: must be an integer in [1, 1000] "
                             f"messages, got {resync_count!r}")
        self._period = period
        self._timeout = float(timeout)
        self._resync_count = resync_count
        self._window = int(math.ceil(timeout / period - 1e-9)) + 1
        self._stream = dict(period_us=period * 1e6,
                            tolerance_us=self._timeout * 1e6,
                            window=self._window)
        self._plausibility = params.plausibility
        # The controllers' range checks (control/blocks/sensor_plausibility.py)
        # without their end-stop pass: an out-of-range gauge at a stop is
        # held here (fresh, module doc), not passed on.
        off = config_array(np.full(5, np.inf))
        self._ranges = PlausibilityConfig.from_params(params)._replace(
            stop_lo=-off, stop_hi=off)
        self._stop_lo, self._stop_hi = joint_stop_bounds(params)

        self.DeclareAbstractInputPort("lcm_status",
                                      AbstractValue.Make(exo_status()))
        self._state_index = self.DeclareAbstractState(
            AbstractValue.Make(DecoderState(
                sensors=_frozen({n: np.zeros(k) for n, k in SENSOR_PORTS.items()}),
                t_field=_frozen({n: np.full(k, -math.inf)
                                 for n, k in SENSOR_PORTS.items()}),
                held=_frozen({n: np.zeros(k, bool)
                              for n, k in SENSOR_PORTS.items()}),
                # The input's value before any message arrives is a
                # default exo_status: treat it as "no message yet".
                last_key=message_key(exo_status(), exo_status))))
        for name, n in SENSOR_PORTS.items():
            self.DeclareVectorOutputPort(
                name, BasicVector(n), self._make_sensor_calc(name),
                prerequisites_of_calc={self.all_state_ticket()})
        for name, n in LOAD_CELL_PORTS.items():
            self.DeclareVectorOutputPort(
                name, BasicVector(n), self._make_cell_calc(name),
                prerequisites_of_calc={self.all_state_ticket()})
        scalars = {
            "enable": lambda s: float(s.enable),
            "fault": lambda s: float(s.fault),
            "valid": lambda s: float(s.valid),
            "status_sequence": lambda s: float(
                -1 if s.sequence is None else s.sequence),
            "status_utime": lambda s: float(0 if s.utime is None else s.utime),
            "has_horizontal_grf": lambda s: float(s.has_horizontal_grf),
        }
        for name, fn in scalars.items():
            self.DeclareVectorOutputPort(
                name, BasicVector(1), self._make_scalar_calc(fn),
                prerequisites_of_calc={self.all_state_ticket()})
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._update)

    # -- accessors -----------------------------------------------------------
    @property
    def timeout(self) -> float:
        return self._timeout

    @property
    def resync_count(self) -> int:
        return self._resync_count

    def decoder_state(self, context) -> DecoderState:
        """The decoder's state (counts, last error) for logs and tests."""
        return context.get_abstract_state(self._state_index).get_value()

    # -- outputs -------------------------------------------------------------
    def _make_sensor_calc(self, name):
        def calc(context, output):
            output.SetFromVector(self.decoder_state(context).sensors[name])
        return calc

    def _make_cell_calc(self, name):
        def calc(context, output):
            output.SetFromVector(self.decoder_state(context).load_cells[name])
        return calc

    def _make_scalar_calc(self, fn):
        def calc(context, output):
            output.SetAtIndex(0, fn(self.decoder_state(context)))
        return calc

    # -- check 1: well-formed --------------------------------------------------
    @staticmethod
    def parse(msg):
        """(readings dict, error): the message's numbers keyed by sensor
        port (+ ``sequence``, ``utime``, ``has_horizontal_grf``,
        ``enable``), or ``None`` and a short reason it is malformed."""
        if isinstance(msg, UndecodableMessage):
            return None, f"undecodable ({msg.error})"
        if not isinstance(msg, exo_status):
            return None, f"not an exo_status: {type(msg).__name__}"
        try:
            n = int(msg.num_joints)
            arrays = {}
            for field in ("joint_position", "joint_velocity", "joint_torque",
                          "grf_left", "grf_right"):
                arrays[field] = np.array(getattr(msg, field), dtype=float)
            pitch = float(msg.backpack_pitch)
            rate = float(msg.backpack_rate)
            seq = msg.sequence
            utime = msg.utime
            horizontal = bool(msg.has_horizontal_grf)
            enable = bool(msg.enable)
            cells = bool(msg.has_load_cells)
            loads = {n: np.array(getattr(msg, n), dtype=float)
                     for n in LOAD_CELL_PORTS}
        except (TypeError, ValueError, AttributeError) as e:
            return None, f"unreadable field ({e})"
        if n != NUM_JOINTS:
            return None, f"num_joints={n}, expected {NUM_JOINTS}"
        for field in ("joint_position", "joint_velocity", "joint_torque"):
            if arrays[field].shape != (NUM_JOINTS,):
                return None, (f"{field} has shape {arrays[field].shape}, "
                              "expected (4,)")
        for field in _GRF:
            if arrays[field].shape != (2,):
                return None, (f"{field} has shape {arrays[field].shape}, "
                              "expected (2,)")
        if not (isinstance(seq, (int, np.integer))
                and isinstance(utime, (int, np.integer))):
            return None, "sequence/utime are not integers"
        if not horizontal:  # FSR: Fx unused and not checked
            for f in _GRF:
                arrays[f][0] = 0.0
        r = {"joint_position": arrays["joint_position"],
             "joint_velocity": arrays["joint_velocity"],
             "joint_torque_measured": arrays["joint_torque"],
             "backpack_pitch": np.array([pitch]),
             "backpack_rate": np.array([rate]),
             "grf_left": arrays["grf_left"], "grf_right": arrays["grf_right"]}
        if not all(np.all(np.isfinite(v)) for v in r.values()):
            return None, "NaN or inf in the message"
        if cells and any(loads[n].shape != (2,) for n in LOAD_CELL_PORTS):
            return None, "a load cell field is not of size 2"
        r.update(sequence=int(seq), utime=int(utime),
                 has_horizontal_grf=horizontal, enable=enable,
                 load_cells=_frozen({
                     n: (np.where(np.isfinite(loads[n]), loads[n], np.nan)
                         if cells else np.full(2, np.nan))
                     for n in LOAD_CELL_PORTS}))
        return r, None

    # -- check 3: plausible ----------------------------------------------------
    def plausible(self, r: dict, s: DecoderState, t: float) -> dict:
        """Port name -> bool array: which elements of the readings ``r`` are
        plausible (module doc), given the last accepted values in ``s`` at
        context time ``t``."""
        pl = self._plausibility
        if not pl.enabled:
            return {n: np.ones(k, bool) for n, k in SENSOR_PORTS.items()}
        checked, _ = check_sensors(
            self._ranges, np.concatenate([r[n] for n in SENSOR_PORTS]))
        ok, k0 = {}, 0
        for name, k in SENSOR_PORTS.items():
            ok[name] = ~np.isnan(checked[k0:k0 + k])
            k0 += k
        tau = r["joint_torque_measured"]
        band = pl.joint_torque_rate_max * (t - s.t_field["joint_torque_measured"])
        ok["joint_torque_measured"] &= ~(
            np.abs(tau - s.sensors["joint_torque_measured"]) > band)
        return ok

    def at_stop(self, r: dict, ok: dict) -> np.ndarray:
        """Joints (4) whose leg has a joint at its mechanical stop in the
        readings ``r`` (plausible angles only; module doc, check 3)."""
        q = np.where(ok["joint_position"], r["joint_position"], np.nan)
        stop = joints_at_stop(self._stop_lo, self._stop_hi,
                              np.r_[0.0, q])
        return stop[1:]

    def _accept(self, r: dict, s: DecoderState, t: float) -> dict:
        """The state changes of accepting readings ``r`` at time ``t``."""
        ok = self.plausible(r, s, t)
        sensors, t_field, held = {}, {}, {}
        n_held, bad, bits = 0, [], Fault.NONE
        for name in SENSOR_PORTS:
            good = ok[name]
            held[name] = ~good
            if good.all():
                sensors[name] = r[name]
                t_field[name] = np.full(good.shape, t)
                continue
            sensors[name] = np.where(good, r[name], s.sensors[name])
            n_held += int(np.count_nonzero(~good))
            # An end-stop impact on the gauge: held, fresh, no fault.
            fresh = (good | self.at_stop(r, ok)
                     if name == "joint_torque_measured" else good)
            t_field[name] = np.where(fresh, t, s.t_field[name])
            if fresh.all():
                continue
            bad.append(f"{name}={np.round(r[name], 3).tolist()}")
            bits |= Fault.GRF_INVALID if name in _GRF else Fault.SENSOR_INVALID
        changes = dict(
            sensors=_frozen(sensors), t_field=_frozen(t_field),
            held=_frozen(held), held_bits=int(bits),
            t_field_min=min(float(v.min()) for v in t_field.values()),
            has_horizontal_grf=r["has_horizontal_grf"],
            load_cells=r["load_cells"],
            enable=r["enable"], sequence=r["sequence"], utime=r["utime"],
            t_last_valid=t, last_invalid=False, resync=False, candidate=None,
            num_accepted=s.num_accepted + 1, num_held=s.num_held + n_held)
        if bad:
            changes["last_error"] = "implausible, held: " + ", ".join(bad)
        return changes

    # -- check 2 and the update ------------------------------------------------
    def _changes(self, msg, s: DecoderState, t: float) -> dict:
        r, error = self.parse(msg)
        if error is None and s.sequence is not None:
            kind, d = classify(r["sequence"], r["utime"], s.sequence, s.utime,
                               **self._stream)
            if kind is Continuity.OLD:
                error = (f"sequence {r['sequence']} / utime {r['utime']} not "
                         f"newer than {s.sequence} / {s.utime} (duplicate "
                         "or late)")
            elif kind is Continuity.JUMP:
                return self._jump(r, s, t, d)
        if error is not None:
            return dict(last_invalid=True, resync=False, last_error=error,
                        num_rejected=s.num_rejected + 1)
        return self._accept(r, s, t)

    def _jump(self, r: dict, s: DecoderState, t: float, d: int) -> dict:
        count = 1
        if s.candidate is not None:
            c_seq, c_utime, c_count = s.candidate
            kind, _ = classify(r["sequence"], r["utime"], c_seq, c_utime,
                               **self._stream)
            if kind is Continuity.CONTINUES:
                count = c_count + 1
        if count >= self._resync_count:
            changes = self._accept(r, s, t)
            changes["num_resyncs"] = s.num_resyncs + 1
            return changes
        return dict(resync=True, last_invalid=False,
                    candidate=(r["sequence"], r["utime"], count),
                    num_jumps=s.num_jumps + 1,
                    last_error=(f"stream jump: sequence {r['sequence']} "
                                f"(d = {d}) / utime {r['utime']} after "
                                f"{s.sequence} / {s.utime}; held, resync "
                                f"{count}/{self._resync_count}"))

    def _update(self, context, state) -> None:
        s: DecoderState = self.decoder_state(context)
        t = context.get_time()
        msg = self.get_input_port(0).Eval(context)
        key = message_key(msg, exo_status)
        if key != s.last_key:
            s = dc.replace(s, last_key=key, **self._changes(msg, s, t))
        # Small tolerance so that exactly `timeout` after acceptance counts
        # as stale despite floating-point tick times.
        limit = self._timeout - 1e-9 * self._period
        stale = (t - s.t_last_valid) >= limit or (
            s.num_accepted > 0 and (t - s.t_field_min) >= limit)
        fault = Fault(s.held_bits)
        if s.last_invalid:
            fault |= Fault.STATUS_INVALID
        if s.resync:
            fault |= Fault.STATUS_RESYNC
        if stale:
            fault |= Fault.STATUS_STALE
        if s.num_accepted > 0 and not s.enable:
            fault |= Fault.DISABLED
        valid = (not stale) and (not s.last_invalid) and s.enable
        state.get_mutable_abstract_state(self._state_index).set_value(
            dc.replace(s, stale=stale, fault=int(fault), valid=valid))
