"""Seeded fuzz of the hardware path and of the controllers' inputs
(tests/_fuzz.py): the properties that must hold whatever arrives.

LCM (2,200 statuses to the LCM-driven loop with the WECC controller, a
third of them mutated: random bytes, truncation, bit flips, NaN / inf,
1e30 and other implausible values, wrong sizes, bad GRF, sequence and
clock backwards, duplicates, replays, jumps, a restarted bridge, the
dead-man released, silences): no exception; every command finite and
within +-80 Nm; exactly zero torque whenever a command is not enabled;
never enabled while the status is stale, invalid or disabled; no
lock-out (the clean statuses after the fuzz are all answered with
torque); one implausible sample gives the command of the held value.

Controllers (2,000 random sensor inputs, 1,000 each to WECC and the
simplified controller: plausible, extreme and non-finite values): no
exception, no NaN, never beyond 80 Nm.
"""

import numpy as np
import pytest

from _fuzz import (base_stream, fuzz_controller, fuzz_lcm, make_loop,
                   status_of)
from exo_drake.hardware.lcmtypes import exo_command
from exo_drake.ports import Fault
from exo_drake.control.factory import make_controller
from exo_drake.runs.simulation import controller_config
from exo_drake.config.scenario import load_scenario

BLOCKING = int(Fault.STATUS_STALE | Fault.STATUS_INVALID | Fault.DISABLED)
HELD = int(Fault.SENSOR_INVALID | Fault.GRF_INVALID)


def _wecc(params, **over):
    sc = load_scenario(None, [f"{k}={v}" for k, v in over.items()])
    return make_controller(controller_config(sc), params)


@pytest.fixture(scope="module")
def lcm_fuzz(params):
    return fuzz_lcm(params, _wecc(params), n=2000, seed=1, clean_tail=200)


def test_lcm_fuzz_never_unsafe(lcm_fuzz):
    r = lcm_fuzz
    assert r.exceptions == 0
    # 2000 fuzzed (about 60 % left valid) + 200 clean statuses
    assert sum(r.kinds.values()) == 2200 and r.kinds["valid"] >= 1300
    cmds = [c for _, c in r.commands]
    assert len(cmds) > 1900      # no tick for undecodable, duplicate, old
    tau = np.array([c.motor_torque for c in cmds])
    assert np.all(np.isfinite(tau)) and np.max(np.abs(tau)) <= 80.0
    for c in cmds:
        if not c.enable:
            assert list(c.motor_torque) == [0.0] * 4 and c.controller_mode == 0
        else:
            assert not c.fault_bits & BLOCKING, c.fault_bits
    # the watchdog answered the silences with zero commands
    assert r.watchdog > 0


def test_lcm_fuzz_no_lockout_and_held_samples_keep_torque(lcm_fuzz):
    r = lcm_fuzz
    # the 200 clean statuses after the fuzz: all answered with torque once
    # the decoder has taken the bridge's stream (at most 3 statuses)
    tail = [c for k, c in r.commands[r.tail_start:]]
    assert len(tail) == 200
    assert all(c.enable for c in tail[3:])
    assert all(not c.fault_bits & ~HELD for c in tail[3:])

    def share(kind):
        answered = [c for k, c in r.commands if k == kind]
        return sum(c.enable for c in answered) / len(answered)
    # a valid status is answered with torque unless the watchdog went stale
    # over the statuses before it or the dead-man was just released; seed 1:
    # 1388 of 1413
    assert share("valid") > 0.95
    # an implausible (finite) element is held and answered with torque, a
    # header bit flip or a jump held as a lost status: most keep torque
    # (seed 1: implausible 99/109, 1e30 53/61, header flips 73/82, jumps
    # 38/46; the rest came while the watchdog was stale)
    for kind in ("implausible", "huge", "flip_header", "jump"):
        assert share(kind) > 0.8, kind
    for kind in ("nonfinite", "wrong_size", "disable"):
        assert share(kind) == 0.0, kind     # rejected / disabled: zero


@pytest.mark.parametrize("field, index, value", [
    ("backpack_rate", None, 10.0),      # the 10 rad/s
    ("joint_torque", 1, 500.0),         # the 500 Nm
    ("joint_torque", 0, 1e30),          # the 1e30
    ("grf_left", 1, 6000.0),
])
def test_one_implausible_sample_gives_the_held_command(params, field, index,
                                                       value):
    """The command of a stream with one implausible reading equals, tick
    for tick and bit for bit, the command of the same stream in which that
    reading kept its previous value; only that tick's fault bit differs."""
    stream = base_stream(params, 0)
    runs = []
    for held in (False, True):
        lcm, loop, clock = make_loop(params, _wecc(params))
        got = []
        lcm.Subscribe("EXO_COMMAND", lambda b: got.append(exo_command.decode(b)))
        prev = None
        for k in range(200):
            clock[0] += 0.003
            m = status_of(stream.tick(k), k, 3000 * k)
            if k == 120:
                old = getattr(prev, field)
                if held:       # the previous value (a foot's force: both)
                    setattr(m, field, old if field == "grf_left"
                            else (old if index is None else
                                  [*getattr(m, field)[:index], old[index],
                                   *getattr(m, field)[index + 1:]]))
                elif index is None:
                    setattr(m, field, value)
                else:
                    x = list(getattr(m, field))
                    x[index] = value
                    setattr(m, field, x)
            prev = m
            lcm.Publish("EXO_STATUS", m.encode())
            loop.poll(0)
            lcm.HandleSubscriptions(0)
        runs.append(got)
    bad, ref = runs
    assert len(bad) == len(ref) == 200
    for k, (a, b) in enumerate(zip(bad, ref)):
        assert a.motor_torque == b.motor_torque and a.enable == b.enable, k
        if k != 120:
            assert a.fault_bits == b.fault_bits, k
    assert bad[120].fault_bits & HELD and not ref[120].fault_bits & HELD
    # and the command was a real one, not zero
    assert bad[120].enable and max(map(abs, bad[120].motor_torque)) > 1.0


@pytest.mark.parametrize("controller", ["wecc", "simplified"])
def test_controller_input_fuzz(params, controller):
    # 1000 inputs each, 2000 in all
    cmds, faults, exceptions = fuzz_controller(
        _wecc(params, controller=controller), n=1000, seed=7)
    assert exceptions == 0
    assert np.all(np.isfinite(cmds)) and np.all(np.isfinite(faults))
    assert np.max(np.abs(cmds)) <= 80.0
    # non-finite inputs are reported: a fault bit on those ticks
    assert np.count_nonzero(faults) > 50
