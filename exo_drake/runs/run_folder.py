"""One run per folder: a run folder is claimed before anything is written.

:class:`RunFolder` creates the folder, holds an exclusive ``flock`` on
``.run.lock`` while the run writes (a dead run's lock is taken over), and
refuses a folder holding a run unless ``overwrite``, which removes exactly
the run's ``files``. :func:`write_text` and :func:`save_npz` write a
temporary file and rename it; an ``OSError`` becomes a one-line
:class:`RunFolderError` naming the file.
"""

from __future__ import annotations

import errno
import fcntl
import os
import time
from pathlib import Path
from typing import Iterable

import numpy as np

RUN_FILES = ("scenario.yaml", "log.npz", "log.partial.npz", "metrics.json",
             "exo.lcmlog")
LOCK_NAME = ".run.lock"


class RunFolderError(ValueError):
    """The run folder cannot be used or written (the message names it)."""


def _why(e: OSError) -> str:
    return e.strerror or str(e) or type(e).__name__


class RunFolder:
    """Claims ``path`` for one run (module doc); a context manager."""

    def __init__(self, path: str | Path, *, overwrite: bool = False,
                 files: Iterable[str] = RUN_FILES) -> None:
        self.path = Path(path)
        self.overwrite = bool(overwrite)
        self.files = tuple(files)
        self._fd: int | None = None

    def claim(self) -> "RunFolder":
        p = self.path
        if p.exists() and not p.is_dir():
            raise RunFolderError(f"{p}: exists and is not a folder")
        try:
            p.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise RunFolderError(f"{p}: cannot create the folder ({_why(e)})") \
                from e
        lock = p / LOCK_NAME
        try:
            fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as e:
            raise RunFolderError(f"{p}: not writable ({_why(e)})") from e
        try:
            # The kernel drops the flock of a run that died, so its folder is
            # taken over; a live run's lock refuses a second one.
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as e:
            owner = os.read(fd, 64).decode(errors="replace").strip() or "?"
            os.close(fd)
            if e.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise RunFolderError(
                    f"{p}: another run (pid {owner}) is writing it; wait for "
                    "it to finish or choose another --out") from e
            raise RunFolderError(f"{p}: cannot lock ({_why(e)})") from e
        self._fd = fd
        try:
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode())
            existing = [f for f in self.files if (p / f).exists()]
            if existing and not self.overwrite:
                raise RunFolderError(
                    f"{p}: already holds a run ({', '.join(existing)}); "
                    "--overwrite replaces it, or choose another --out")
            for f in existing:
                (p / f).unlink()
        except OSError as e:
            self.release()
            raise RunFolderError(f"{p}: not writable ({_why(e)})") from e
        except RunFolderError:
            self.release()
            raise
        return self

    def release(self) -> None:
        if self._fd is None:
            return
        try:
            (self.path / LOCK_NAME).unlink()
        except OSError:
            pass
        os.close(self._fd)   # drops the flock
        self._fd = None

    def __enter__(self) -> "RunFolder":
        return self.claim()

    def __exit__(self, *exc) -> None:
        self.release()


def fresh_default_folder(base: Path) -> Path:
    """``base``, or ``base-2``, ``base-3``, ... if it is taken (for default
    run-folder names, which two runs in one second would share)."""
    if not base.exists():
        return base
    for i in range(2, 1000):
        cand = base.with_name(f"{base.name}-{i}")
        if not cand.exists():
            return cand
    return base.with_name(f"{base.name}-{int(time.time() * 1e6)}")


def write_text(path: Path, text: str) -> None:
    """``path.write_text`` raising :class:`RunFolderError` naming the file."""
    try:
        Path(path).write_text(text)
    except OSError as e:
        raise RunFolderError(f"{path}: cannot write ({_why(e)})") from e


def save_npz(path: Path, arrays: dict) -> None:
    """Write ``arrays`` as a compressed ``.npz`` via a temporary file and a
    rename, so an interrupted or failed write never leaves a truncated log;
    :class:`RunFolderError` naming the file on failure (full disk, ...)."""
    path = Path(path)
    tmp = path.with_name(path.stem + ".partial.npz")
    try:
        np.savez_compressed(tmp, **arrays)
        os.replace(tmp, path)
    except OSError as e:
        try:
            tmp.unlink()
        except OSError:
            pass
        raise RunFolderError(f"{path}: cannot write ({_why(e)})") from e


def default_out(kind: str) -> Path:
    """``runs/<date>-<kind>`` (``-2``, ``-3``, ... if taken)."""
    return fresh_default_folder(Path("runs") / (time.strftime("%Y%m%d-%H%M%S")
                                                + f"-{kind}"))
