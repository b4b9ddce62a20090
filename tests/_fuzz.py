"""Seeded fuzzers of the hardware path (tests/test_fuzz.py).

:func:`fuzz_lcm` plays a robot-side bridge that misbehaves: it publishes a
walking-like stream of ``exo_status`` messages (:func:`base_stream`) on
``memq://`` to the real LCM-driven controller loop with
the WECC controller, and mutates each message with some probability:
random bytes, truncation, bit flips (header or anywhere), NaN / inf, finite
but implausible values (1e30, 10 rad/s, 500 Nm, 6000 N, ...), wrong array
sizes, bad GRF, sequence or clock going backwards, duplicates, replays of
old messages, single sequence / clock jumps, a restarted bridge, the
dead-man released, silences. Every command the loop publishes is
collected, with the kind of message it answered.

:func:`fuzz_controller` feeds random sensor inputs straight to a
controller Diagram, tick by tick.
"""

from __future__ import annotations

import dataclasses as dc
import math
from collections import Counter

import numpy as np
from pydrake.lcm import DrakeLcm

from exo_drake.runs.bench import DiagramTicker, SensorStream
from exo_drake.hardware.auth import MessageAuth
from exo_drake.hardware.driven_loop import ControllerLoop
from exo_drake.hardware.interface import make_hardware_diagram
from exo_drake.hardware.lcmtypes import exo_command, exo_status
from exo_drake.ports import SENSOR_PORTS

H = 0.003
STATUS, COMMAND = "EXO_STATUS", "EXO_COMMAND"
KINDS = {  # kind -> probability (the rest: valid)
    "random_bytes": 0.02, "truncated": 0.02, "flip_header": 0.04,
    "flip_any": 0.04, "nonfinite": 0.03, "huge": 0.03, "implausible": 0.05,
    "wrong_size": 0.02, "bad_grf": 0.02, "seq_back": 0.02, "time_back": 0.02,
    "duplicate": 0.02, "replay": 0.02, "jump": 0.02, "restart": 0.005,
    "disable": 0.02, "silence": 0.01,
}
_FIELDS = ("joint_position", "joint_velocity", "joint_torque",
           "backpack_pitch", "backpack_rate", "grf_left", "grf_right")


@dc.dataclass
class LcmFuzzResult:
    kinds: Counter                 # messages sent by kind
    commands: list                 # (kind answered, exo_command)
    watchdog: int                  # watchdog commands (silences)
    exceptions: int
    tail_start: int = 0            # index of the first answer to the clean tail

    def count(self, pred) -> int:
        return sum(1 for k, c in self.commands if pred(k, c))


def status_of(reading: dict, seq: int, utime: int) -> exo_status:
    m = exo_status()
    m.utime, m.sequence, m.num_joints = int(utime), int(seq), 4
    m.joint_position = [float(x) for x in reading["joint_position"]]
    m.joint_velocity = [float(x) for x in reading["joint_velocity"]]
    m.joint_torque = [float(x) for x in reading["joint_torque_measured"]]
    m.backpack_pitch = float(reading["backpack_pitch"][0])
    m.backpack_rate = float(reading["backpack_rate"][0])
    m.grf_left = [float(x) for x in reading["grf_left"]]
    m.grf_right = [float(x) for x in reading["grf_right"]]
    m.has_horizontal_grf, m.enable = True, True
    return m


def _set_element(m: exo_status, rng, value) -> None:
    f = _FIELDS[rng.integers(len(_FIELDS))]
    v = getattr(m, f)
    if isinstance(v, float):
        setattr(m, f, float(value))
    else:
        v = list(v)
        v[rng.integers(len(v))] = float(value)
        setattr(m, f, v)


def _flip(data: bytes, rng, lo: int = 0, hi: int | None = None) -> bytes:
    b = bytearray(data)
    hi = len(b) if hi is None else min(hi, len(b))
    i = int(rng.integers(lo, hi))
    b[i] ^= 1 << int(rng.integers(8))
    return bytes(b)


def base_stream(params, seed: int, n: int = 1000) -> SensorStream:
    """3 s of plausible, smooth walking-like readings (one 3 s stride):
    sinusoidal joint angles around a slow-walking range with their rates,
    gauge torques of +-20 Nm, loads alternating between the feet (both
    feet loaded in double stance), a little sensor noise. Cheap to make
    (the realistic :func:`~exo_drake.runs.bench.walking_stream` fits the
    person's gait first, ~10 s); played forwards and backwards so the
    readings never jump."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * H
    w = 2 * np.pi / 3.0
    ph = np.array([0.0, 0.0, np.pi, np.pi])
    amp = np.array([0.3, 0.4, 0.3, 0.4])
    mid = np.array([0.1, -0.45, 0.1, -0.45])
    q = mid + amp * np.sin(w * t[:, None] + ph)
    v = amp * w * np.cos(w * t[:, None] + ph) + rng.normal(0, 5e-3, (n, 4))
    tau = 20.0 * np.sin(w * t[:, None] + ph + 1.0) + rng.normal(0, 0.1, (n, 4))
    left = np.clip(0.5 + 0.9 * np.sin(w * t), 0.0, 1.0)
    weight = (71.6 + params.exo_mass) * 9.81
    fz = np.column_stack([left, 1.0 - left]) * weight
    fx = 0.05 * fz * np.sin(2 * w * t)[:, None]
    data = {"joint_position": q, "joint_velocity": v,
            "joint_torque_measured": tau,
            "backpack_pitch": (0.03 * np.sin(w * t))[:, None],
            "backpack_rate": (0.03 * w * np.cos(w * t))[:, None],
            "grf_left": np.column_stack([fx[:, 0], fz[:, 0]]),
            "grf_right": np.column_stack([fx[:, 1], fz[:, 1]])}
    return SensorStream(t, data)


def _pingpong(k: int, n: int) -> int:
    k %= 2 * n
    return k if k < n else 2 * n - 1 - k


def make_loop(params, controller):
    lcm = DrakeLcm("memq://")
    clock = [0.0]
    loop = ControllerLoop(make_hardware_diagram(params, controller=controller),
                          params, lcm=lcm, auth=MessageAuth.insecure(),
                          clock=lambda: clock[0])
    return lcm, loop, clock


def fuzz_lcm(params, controller, *, n: int, seed: int,
             kinds: dict = KINDS, clean_tail: int = 0) -> LcmFuzzResult:
    """Send ``n`` statuses (some mutated) and then ``clean_tail`` valid
    ones continuing the bridge's current stream; collect every command."""
    rng = np.random.default_rng(seed)
    stream = base_stream(params, seed)
    lcm, loop, clock = make_loop(params, controller)
    got: list[exo_command] = []
    lcm.Subscribe(COMMAND, lambda b: got.append(exo_command.decode(b)))
    sent: Counter = Counter()
    commands, history = [], []
    exceptions = watchdog = 0
    seq, utime, k = 0, 0, 0      # the bridge's own counters
    names, probs = list(kinds), np.array(list(kinds.values()))
    tail_start = 0
    for i in range(n + clean_tail):
        if i == n:
            tail_start = len(commands)
        clock[0] += H
        msg = status_of(stream.tick(_pingpong(k, stream.n)), seq, utime)
        kind = "valid"
        if i < n:
            u = rng.random()
            j = np.searchsorted(np.cumsum(probs), u)
            kind = names[j] if j < len(names) else "valid"
        data = None
        if kind == "random_bytes":
            data = rng.integers(0, 256, int(rng.integers(0, 200)),
                                dtype=np.uint8).tobytes()
        elif kind == "truncated":
            raw = msg.encode()
            data = raw[:int(rng.integers(0, len(raw)))]
        elif kind == "flip_header":      # utime and sequence: bytes 8..20
            data = _flip(msg.encode(), rng, 8, 20)
        elif kind == "flip_any":
            data = _flip(msg.encode(), rng)
        elif kind == "nonfinite":
            _set_element(msg, rng, [math.nan, math.inf, -math.inf][
                int(rng.integers(3))])
        elif kind == "huge":
            _set_element(msg, rng, 1e30 * (1 if rng.random() < 0.5 else -1))
        elif kind == "implausible":
            f, v = [("backpack_rate", 10.0), ("joint_torque", 500.0),
                    ("joint_velocity", 10.0), ("grf_left", 6000.0),
                    ("joint_position", 3.0), ("backpack_pitch", 1.5)][
                int(rng.integers(6))]
            if isinstance(getattr(msg, f), float):
                setattr(msg, f, v)
            else:
                x = list(getattr(msg, f))
                x[int(rng.integers(len(x)))] = v
                setattr(msg, f, x)
        elif kind == "wrong_size":
            m = int(rng.choice([3, 5]))
            msg.num_joints = m
            for f in ("joint_position", "joint_velocity", "joint_torque"):
                setattr(msg, f, (list(getattr(msg, f)) + [0.0])[:m])
        elif kind == "bad_grf":
            msg.grf_right = [math.nan, 300.0] if rng.random() < 0.5 else \
                [0.0, -500.0]
        elif kind == "seq_back":
            msg.sequence = seq - int(rng.integers(1, 10))
        elif kind == "time_back":
            msg.utime = utime - int(rng.integers(1, 100_000))
        elif kind == "duplicate" and history:
            data = history[-1]
        elif kind == "replay" and history:
            data = history[int(rng.integers(len(history)))]
        elif kind == "jump":
            if rng.random() < 0.5:
                msg.utime = 2 ** 62
            else:
                msg.sequence = (seq + 100_000 + 2 ** 31) % 2 ** 32 - 2 ** 31
        elif kind == "restart":
            seq, utime = 0, (0 if rng.random() < 0.5 else utime)
            msg.sequence, msg.utime = seq, utime
        elif kind == "disable":
            msg.enable = False
        sent[kind] += 1
        if kind == "silence":
            for _ in range(int(rng.integers(1, 10))):
                clock[0] += H
                seq, utime, k = seq + 1, utime + 3000, k + 1
                w = loop.check_watchdog()
                watchdog += w is not None
            continue
        if data is None:
            data = msg.encode()
        history.append(data)
        before = len(got)
        lcm.Publish(STATUS, data)
        try:
            loop.poll(0)
        except Exception:  # the loop must never raise
            exceptions += 1
        lcm.HandleSubscriptions(0)
        commands += [(kind, c) for c in got[before:]]
        seq, utime, k = seq + 1, utime + 3000, k + 1
    if clean_tail == 0:
        tail_start = len(commands)
    return LcmFuzzResult(sent, commands, watchdog, exceptions, tail_start)


def random_readings(rng, n: int) -> list[dict]:
    """Sensor inputs for a controller: plausible, extreme and non-finite
    values mixed, each port drawn on its own."""
    out = []
    specials = np.array([0.0, 1e30, -1e30, math.nan, math.inf, -math.inf,
                         1e-300, 5e3])
    for _ in range(n):
        r = {}
        for name, size in SENSOR_PORTS.items():
            u = rng.random()
            if u < 0.6:
                scale = {"grf_left": 600.0, "grf_right": 600.0,
                         "joint_torque_measured": 60.0}.get(name, 1.5)
                x = rng.normal(0.0, scale, size)
                if name.startswith("grf"):
                    x[1] = abs(x[1])
            elif u < 0.85:
                x = rng.choice(specials, size)
            else:
                x = rng.uniform(-1e6, 1e6, size)
            r[name] = x
        out.append(r)
    return out


def fuzz_controller(controller, *, n: int, seed: int, period: float = H):
    """(commands (n, 4), faults (n,), exceptions) of ``controller`` over
    ``n`` random readings."""
    ticker = DiagramTicker(controller, period=period)
    cmds = np.full((n, 4), np.nan)
    faults = np.zeros(n)
    exceptions = 0
    for i, r in enumerate(random_readings(np.random.default_rng(seed), n)):
        try:
            cmds[i] = ticker(r)
            faults[i] = controller.GetOutputPort("fault").Eval(
                ticker.context)[0]
        except Exception:
            exceptions += 1
    return cmds, faults, exceptions
