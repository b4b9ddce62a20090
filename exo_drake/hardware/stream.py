"""Does a status continue the stream? The one rule for sequence and clock
jumps, shared by the decoder and the LCM-driven loop.

Against the last accepted ``(seq_ref, utime_ref)``, with ``d = seq - seq_ref``
(signed int32) and period ``h``:

- ``CONTINUES``: d >= 1, utime > utime_ref and
  ``|utime - (utime_ref + d h)| <= tolerance + DRIFT |d| h``;
- ``OLD``: ``-window <= d <= 0``, clock agreeing (a duplicate or overtaken status);
- ``JUMP``: anything else (never moves the reference by itself).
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
