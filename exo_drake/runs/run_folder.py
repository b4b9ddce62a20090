"""One run per folder: a run folder is claimed before anything is written.

One folder per run. :class:`RunFolder` creates it, holds an exclusive
``flock`` on ``.run.lock`` while the run writes (a dead run's lock is taken
over), and refuses a folder holding a run unless ``overwrite``, which
removes exactly the run's ``files``. :func:`write_text`, :func:`save_npz`
and :func:`atomic_output` write a temporary file, ``fsync`` it and rename
it, so a file is whole or absent; an ``OSError`` becomes a one-line
:class:`RunFolderError` naming the file. A run is complete only when
:func:`mark_complete` has written ``complete.json`` (each file's size);
:func:`is_complete` is the one test readers use (resuming experiments,
sweeps and tuning).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import time
from pathlib import Path
from typing import Iterable, Iterator

import numpy as np

from exo_drake.config.scenario import (ScenarioError, load_scenario,
                                       scenario_to_yaml)

COMPLETE_NAME = "complete.json"
RUN_FILES = ("scenario.yaml", "log.npz", "log.partial.npz", "metrics.json",
             "exo.lcmlog", COMPLETE_NAME)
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
            for f in self.files:   # left by a run that was killed
                partial_name(p / f).unlink(missing_ok=True)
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


def _sync_folder(folder: Path) -> None:
    """``fsync`` a folder, so the renames in it are on disk."""
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def partial_name(path: str | Path) -> Path:
    """The temporary name ``path`` is written under (module doc)."""
    path = Path(path)
    return path.with_name(f".{path.name}.partial")


@contextlib.contextmanager
def atomic_output(path: str | Path, *, partial: Path | None = None
                  ) -> Iterator[Path]:
    """The temporary path to write ``path``'s content to (module doc): on a
    clean exit it is synced and renamed to ``path``; on an ``OSError``
    (inside or while syncing) it is removed and a :class:`RunFolderError`
    names ``path``; on any other exception it is removed and the exception
    goes on."""
    path = Path(path)
    tmp = partial if partial is not None else partial_name(path)
    try:
        yield tmp
    except OSError as e:
        tmp.unlink(missing_ok=True)
        raise RunFolderError(f"{path}: cannot write ({_why(e)})") from e
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    commit(tmp, path)


def commit(tmp: str | Path, path: str | Path) -> None:
    """Sync the finished temporary file ``tmp`` and rename it to ``path``
    (then sync the folder); on failure remove it and raise
    :class:`RunFolderError` naming ``path``."""
    tmp, path = Path(tmp), Path(path)
    try:
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
        _sync_folder(path.parent)
    except OSError as e:
        tmp.unlink(missing_ok=True)
        raise RunFolderError(f"{path}: cannot write ({_why(e)})") from e


def write_bytes(path: str | Path, data: bytes) -> None:
    """``data`` to ``path`` whole or not at all (:func:`atomic_output`)."""
    with atomic_output(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)


def write_text(path: str | Path, text: str) -> None:
    """``text`` to ``path`` whole or not at all (:func:`atomic_output`);
    :class:`RunFolderError` naming the file on failure (full disk, ...)."""
    write_bytes(path, text.encode())


def save_npz(path: str | Path, arrays: dict) -> None:
    """Write ``arrays`` as an ``.npz`` whole or not at all
    (:func:`atomic_output`; the temporary file is ``<stem>.partial.npz``,
    since ``numpy`` adds ``.npz`` to a name without it), so an interrupted
    or failed write never leaves a truncated log; :class:`RunFolderError`
    naming the file on failure (full disk, ...). Not compressed: a 65 s
    trial's log (14.0 MB of sensor noise and contact forces) deflates only
    to 11.4 MB, and deflating it and its six checkpoints took ≈ 2 s of the
    trial's ≈ 20 (docs/performance.md, "The log written as it is")."""
    path = Path(path)
    with atomic_output(path, partial=path.with_name(
            path.stem + ".partial.npz")) as tmp:
        np.savez(tmp, **arrays)


def mark_complete(folder: str | Path, files: Iterable[str]) -> None:
    """Mark the run in ``folder`` complete (module doc): ``files`` (its
    names in the folder) must all be there; their sizes go into
    ``complete.json``, written whole, and the folder is synced."""
    folder = Path(folder)
    sizes = {}
    for name in files:
        try:
            sizes[name] = (folder / name).stat().st_size
        except OSError as e:
            raise RunFolderError(f"{folder / name}: missing, the run is not "
                                 f"complete ({_why(e)})") from e
    write_text(folder / COMPLETE_NAME,
               json.dumps({"complete": True, "files": sizes}, indent=1) + "\n")


def is_complete(folder: str | Path) -> bool:
    """Whether ``folder`` holds a complete run (module doc): its
    ``complete.json`` is readable and every file it lists is there with
    that size."""
    folder = Path(folder)
    try:
        marker = json.loads((folder / COMPLETE_NAME).read_text())
        files = marker["files"]
        return bool(marker.get("complete")) and isinstance(files, dict) and all(
            (folder / name).stat().st_size == size
            for name, size in files.items())
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return False


def scenario_text(path: str | Path) -> str:
    """A run folder's scenario.yaml as the current loader writes it (a
    folder of an earlier, flat scenario reads through its shorthands); its
    text as it is if it does not load."""
    text = Path(path).read_text()
    try:
        return scenario_to_yaml(load_scenario(path, validate=False))
    except ScenarioError:
        return text


def resume_state(folder: str | Path, planned_yaml: str) -> str:
    """What a rerun finds in a trial's run folder, for the scenario it plans
    (``scenario_to_yaml``): ``"empty"`` (no run there), ``"complete"`` (a
    complete run of that scenario: reuse it), ``"partial"`` (a run of that
    scenario that did not finish -- killed, interrupted, a full disk --:
    run it again) or ``"other"`` (a run of another scenario: refuse)."""
    d = Path(folder)
    if not any((d / f).exists() for f in RUN_FILES):
        return "empty"
    try:
        same = scenario_text(d / "scenario.yaml") == planned_yaml
    except OSError:
        same = False
    if not same:
        # a run killed before its scenario.yaml was written is partial
        other = (d / "scenario.yaml").exists() or is_complete(d)
        return "other" if other else "partial"
    return "complete" if is_complete(d) else "partial"


def default_out(kind: str) -> Path:
    """``runs/<date>-<kind>`` (``-2``, ``-3``, ... if taken)."""
    return fresh_default_folder(Path("runs") / (time.strftime("%Y%m%d-%H%M%S")
                                                + f"-{kind}"))
