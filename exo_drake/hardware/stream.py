"""Does a status continue the stream? The one rule for sequence and clock
jumps, shared by the status decoder (:mod:`~exo_drake.hardware.decoder`:
accept, reject, or hold and resync) and the LCM-driven loop
(:mod:`~exo_drake.hardware.driven_loop`: how many ticks a status is worth).

A robot-side bridge numbers its statuses ``sequence`` (+1 a message, int32
wraparound) and stamps them ``utime`` (its clock, us), one control period
``h`` apart. Against the last accepted status ``(seq_ref, utime_ref)`` a
new one with ``d = seq - seq_ref`` (as a signed int32 difference) is

- ``CONTINUES`` when ``d >= 1``, ``utime > utime_ref`` and its clock
  agrees with its sequence:
  ``|utime - (utime_ref + d h)| <= tolerance + DRIFT |d| h``
  (``tolerance``: the decoder's watchdog timeout, 3 periods by default;
  ``DRIFT``: 10 % clock-rate mismatch between the bridge's stamps and its
  tick). Lost statuses (``d`` = 2, 3, ...) and a stream resuming after a
  silence (``d`` and the clock both far on) continue it;
- ``OLD`` when ``-window <= d <= 0`` and the clock agrees: a duplicate or a
  late status overtaken by newer ones (``window``: the loop's ``max_gap``);
- ``JUMP`` otherwise: the sequence or the clock jumped alone (a corrupted
  header, a forged or replayed message, two bridges on one channel) or
  both went back further than ``window`` (a restarted bridge). One such
  message must not move the reference, or every later status of the real
  stream would look old; a new stream is taken only after it has been
  consistent for several messages (the decoder's resync rule).
"""

from __future__ import annotations

import enum

DRIFT = 0.1
_INT32 = 2 ** 32


class Continuity(enum.Enum):
    CONTINUES = "continues"
    OLD = "old"
    JUMP = "jump"


def sequence_difference(seq: int, ref: int) -> int:
    """``seq - ref`` as a signed int32 difference (wraparound aware)."""
    d = (int(seq) - int(ref)) % _INT32
    return d - _INT32 if d >= _INT32 // 2 else d


def classify(seq: int, utime: int, ref_seq: int, ref_utime: int, *,
             period_us: float, tolerance_us: float, window: int
             ) -> tuple[Continuity, int]:
    """(kind, d) of a status against the reference (module doc)."""
    d = sequence_difference(seq, ref_seq)
    expected = ref_utime + d * period_us
    if abs(int(utime) - expected) > tolerance_us + DRIFT * abs(d) * period_us:
        return Continuity.JUMP, d
    if d >= 1:
        if int(utime) <= int(ref_utime):
            return Continuity.JUMP, d   # the clock must move on
        return Continuity.CONTINUES, d
    if d >= -window:
        return Continuity.OLD, d
    return Continuity.JUMP, d
