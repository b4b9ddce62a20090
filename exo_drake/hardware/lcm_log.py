"""LCM event logs of the exo channels: record in-process, read for replay.

Ordinary ``lcm.EventLog`` files (``lcm-logger``'s format). In one process
(lockstep over ``memq://``) :class:`LcmLogRecorder` writes them, each event
stamped with its message's ``utime`` (deterministic). :func:`read_events` /
:func:`read_log` read them here, not with ``lcm.EventLog`` (which stops at
the first corrupt header): a corrupt region is skipped to the next plausible
28-byte header (sync word ``0xEDA1DA01``) and counted.
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Iterable, NamedTuple

import lcm as lcm_py

from exo_drake.hardware.interface import COMMAND_CHANNEL, STATUS_CHANNEL

# An lcm-gen message starts with its 8-byte fingerprint; both exo messages
# then start with ``int64_t utime`` (big-endian).
_UTIME = struct.Struct(">q")
_HEADER = struct.Struct(">IqqII")     # sync, event number, timestamp, lengths
_SYNC = 0xEDA1DA01
_SYNC_BYTES = _SYNC.to_bytes(4, "big")
MAX_CHANNEL = 256


class LogEvent(NamedTuple):
    timestamp: int   # us
    channel: str
    data: bytes


class LogRead(NamedTuple):
    """The events of a log and what was skipped reading it."""

    events: list
    skipped_regions: int     # corrupt regions skipped
    skipped_bytes: int       # their bytes (a truncated last event included)


def message_utime(data: bytes) -> int | None:
    """The leading ``utime`` of an encoded exo message (None if too short)."""
    if len(data) < 16:
        return None
    return _UTIME.unpack_from(data, 8)[0]


class LcmLogRecorder:
    """Writes every message on ``channels`` of a ``DrakeLcm`` to an LCM
    event log (messages are dispatched when anyone calls
    ``HandleSubscriptions`` on that ``DrakeLcm``, e.g. the loops of the
    lockstep run). Event timestamp = the
    message's ``utime`` (the last timestamp for an undecodable one)."""

    def __init__(self, drake_lcm, path: str | Path,
                 channels: Iterable[str] = (STATUS_CHANNEL, COMMAND_CHANNEL)
                 ) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._log = lcm_py.EventLog(str(self.path), "w", overwrite=True)
        self._last = 0
        self.num_events = 0
        for ch in channels:
            drake_lcm.Subscribe(ch, self._handler(ch))

    def _handler(self, channel: str):
        def handle(data: bytes) -> None:
            if self._log is None:
                return
            ts = message_utime(data)
            ts = self._last if ts is None else ts
            self._last = ts
            self._log.write_event(int(ts), channel, bytes(data))
            self.num_events += 1
        return handle

    def close(self) -> None:
        if self._log is not None:
            self._log.close()
            self._log = None


def _event_at(buf: bytes, pos: int):
    """(LogEvent, end) of a plausible event starting at ``pos``, or None."""
    if pos + _HEADER.size > len(buf):
        return None
    sync, _, ts, clen, dlen = _HEADER.unpack_from(buf, pos)
    if sync != _SYNC or not 1 <= clen <= MAX_CHANNEL:
        return None
    start = pos + _HEADER.size
    end = start + clen + dlen
    if end > len(buf):
        return None
    raw = buf[start:start + clen]
    if not all(0x21 <= b < 0x7F for b in raw):
        return None
    return LogEvent(ts, raw.decode("ascii"), buf[start + clen:end]), end


def read_log(path: str | Path, channels: Iterable[str] | None = None
             ) -> LogRead:
    """Events of an LCM log (all channels, or only ``channels``), in file
    order, skipping corrupt regions (module doc). Raises
    ``FileNotFoundError`` for a missing file and ``ValueError`` for one
    with no event at all."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"LCM log {path} does not exist")
    try:
        buf = path.read_bytes()
    except OSError as e:
        raise ValueError(f"{path}: cannot read ({e.strerror or e})") from e
    wanted = None if channels is None else set(channels)
    events, regions, skipped, pos, found = [], 0, 0, 0, 0
    while pos < len(buf):
        got = _event_at(buf, pos)
        if got is not None:
            ev, pos = got
            found += 1
            if wanted is None or ev.channel in wanted:
                events.append(ev)
            continue
        nxt = buf.find(_SYNC_BYTES, pos + 1)
        while nxt != -1 and _event_at(buf, nxt) is None:
            nxt = buf.find(_SYNC_BYTES, nxt + 1)
        end = len(buf) if nxt == -1 else nxt
        regions += 1
        skipped += end - pos
        pos = end
    if found == 0 and len(buf):
        raise ValueError(f"{path}: not an LCM log (no event in "
                         f"{len(buf)} bytes)")
    return LogRead(events, regions, skipped)


def read_events(path: str | Path,
                channels: Iterable[str] | None = None) -> list[LogEvent]:
    """The events of :func:`read_log` (corrupt regions skipped)."""
    return read_log(path, channels).events
