"""LCM event logs of the exo channels: record in-process, read for replay.

Ordinary ``lcm.EventLog`` files (``lcm-logger``'s format). In one process
(lockstep over ``memq://``) :class:`LcmLogRecorder` writes them, each event
stamped with its message's ``utime`` (deterministic). :func:`read_events` /
:func:`read_log` read them here, not with ``lcm.EventLog`` (which stops at
the first corrupt header): a corrupt region is skipped to the next plausible
28-byte header (sync word ``0xEDA1DA01``) and counted.
"""

from __future__ import annotations

import os
import struct
from pathlib import Path
from typing import Iterable, Iterator, NamedTuple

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
    event log at ``path`` (messages are dispatched when anyone calls
    ``HandleSubscriptions`` on that ``DrakeLcm``, e.g. the loops of the
    lockstep run). Event timestamp = the message's ``utime`` (the last
    timestamp for an undecodable one).

    The events are written here in ``lcm.EventLog``'s format (the module
    doc's header, event numbers from 0) through Python's buffered file, so
    a failed write (a full disk) is an ``OSError`` and not a short file
    without a word: the first one stops the recording, :attr:`error` keeps
    it and :meth:`close` raises it. (``lcm.EventLog.write_event`` left a
    truncated log and an error naming no file on a full disk.) The caller
    decides where ``path`` is: the lockstep run records to a temporary
    name and renames it when the run is on disk (``runs/run_folder.py``)."""

    def __init__(self, drake_lcm, path: str | Path,
                 channels: Iterable[str] = (STATUS_CHANNEL, COMMAND_CHANNEL)
                 ) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "wb")
        self._last = 0
        self.num_events = 0
        self.error: OSError | None = None
        for ch in channels:
            drake_lcm.Subscribe(ch, self._handler(ch))

    def _handler(self, channel: str):
        raw = channel.encode("ascii")

        def handle(data: bytes) -> None:
            if self._file is None or self.error is not None:
                return
            ts = message_utime(data)
            ts = self._last if ts is None else ts
            self._last = ts
            data = bytes(data)
            try:
                self._file.write(_HEADER.pack(_SYNC, self.num_events, int(ts),
                                              len(raw), len(data)))
                self._file.write(raw)
                self._file.write(data)
            except OSError as e:
                self.error = e
                return
            self.num_events += 1
        return handle

    def close(self) -> None:
        """Flush and close the file; raises the first write error (once)."""
        if self._file is None:
            return
        f, self._file = self._file, None
        try:
            f.close()
        except OSError as e:
            self.error = self.error or e
        if self.error is not None:
            raise self.error


class LogFile:
    """The events of an LCM log file, read as a stream (module doc): an
    iterable that reads the file again each time it is iterated, holding
    one event at a time, so memory does not grow with the number of
    events. ``channels``: only those (the data of other events is never
    read). After an iteration, :attr:`skipped_regions`,
    :attr:`skipped_bytes` and :attr:`found` (plausible events, every
    channel) describe the file. Raises ``FileNotFoundError`` for a missing
    file and ``ValueError`` for one that cannot be read or holds no event
    at all."""

    def __init__(self, path: str | Path, channels: Iterable[str] | None = None,
                 *, chunk: int = 1 << 16) -> None:
        self.path = Path(path)
        self.channels = None if channels is None else frozenset(channels)
        self._chunk = int(chunk)
        self.skipped_regions = 0
        self.skipped_bytes = 0
        self.found = 0
        if not self.path.is_file():
            raise FileNotFoundError(f"LCM log {self.path} does not exist")

    def _event_at(self, f, pos: int, size: int):
        """(LogEvent or None if not wanted, end) of a plausible event at
        ``pos``, or None (the file position is then undefined)."""
        if pos + _HEADER.size > size:
            return None
        f.seek(pos)
        head = f.read(_HEADER.size)
        if len(head) < _HEADER.size:
            return None
        sync, _, ts, clen, dlen = _HEADER.unpack(head)
        if sync != _SYNC or not 1 <= clen <= MAX_CHANNEL:
            return None
        end = pos + _HEADER.size + clen + dlen
        if end > size:
            return None
        raw = f.read(clen)
        if len(raw) < clen or not all(0x21 <= b < 0x7F for b in raw):
            return None
        channel = raw.decode("ascii")
        if self.channels is not None and channel not in self.channels:
            return None, end
        data = f.read(dlen)
        if len(data) < dlen:
            return None
        return LogEvent(ts, channel, data), end

    def _next_plausible(self, f, pos: int, size: int) -> int:
        """The offset of the next plausible event after ``pos`` (``size``
        if none), scanning for the sync word a chunk at a time."""
        start = pos + 1
        while start < size:
            f.seek(start)
            block = f.read(self._chunk + len(_SYNC_BYTES) - 1)
            i = block.find(_SYNC_BYTES)
            while i != -1:
                cand = start + i
                if self._event_at(f, cand, size) is not None:
                    return cand
                i = block.find(_SYNC_BYTES, i + 1)
            start += self._chunk
        return size

    def __iter__(self) -> Iterator[LogEvent]:
        self.skipped_regions = self.skipped_bytes = self.found = 0
        try:
            f = open(self.path, "rb", buffering=self._chunk)
        except OSError as e:
            raise ValueError(f"{self.path}: cannot read "
                             f"({e.strerror or e})") from e
        with f:
            size = os.fstat(f.fileno()).st_size
            pos = 0
            while pos < size:
                got = self._event_at(f, pos, size)
                if got is not None:
                    ev, pos = got
                    self.found += 1
                    if ev is not None:
                        yield ev
                    continue
                nxt = self._next_plausible(f, pos, size)
                self.skipped_regions += 1
                self.skipped_bytes += nxt - pos
                pos = nxt
        if self.found == 0 and size:
            raise ValueError(f"{self.path}: not an LCM log (no event in "
                             f"{size} bytes)")


def read_log(path: str | Path, channels: Iterable[str] | None = None
             ) -> LogRead:
    """Events of an LCM log (all channels, or only ``channels``), in file
    order, skipping corrupt regions (module doc), as a list (for a big
    file, iterate a :class:`LogFile` instead). Raises
    ``FileNotFoundError`` for a missing file and ``ValueError`` for one
    with no event at all."""
    log = LogFile(path, channels)
    events = list(log)
    return LogRead(events, log.skipped_regions, log.skipped_bytes)


def read_events(path: str | Path,
                channels: Iterable[str] | None = None) -> list[LogEvent]:
    """The events of :func:`read_log` (corrupt regions skipped)."""
    return read_log(path, channels).events
