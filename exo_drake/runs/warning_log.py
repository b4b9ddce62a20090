"""Python warnings of a run kept in its folder instead of on the terminal.

Third-party libraries (statsmodels on small samples, pandas inside it) warn
through :mod:`warnings`; in a long experiment those lines scroll the
progress bar away and say nothing the report does not. Within
:func:`captured_warnings` every warning is recorded (each occurrence, not
only the first per location), and on exit written one per line to the log
file, with a count per category and source package at its top; the caller
prints the one-line :meth:`WarningLog.summary`. Warnings of worker
processes are theirs to handle.
"""

from __future__ import annotations

import contextlib
import dataclasses as dc
import warnings
from collections import Counter
from pathlib import Path
from typing import Iterator

LOG_NAME = "warnings.log"


def _package(filename: str) -> str:
    """``statsmodels`` for ``.../site-packages/statsmodels/base/model.py``."""
    parts = Path(filename).parts
    for marker in ("site-packages", "dist-packages"):
        if marker in parts:
            i = parts.index(marker)
            if i + 1 < len(parts):
                return Path(parts[i + 1]).stem
    return Path(filename).stem


@dc.dataclass
class WarningLog:
    path: Path
    lines: list[str] = dc.field(default_factory=list)
    counts: Counter = dc.field(default_factory=Counter)  # (package, category)

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def summary(self) -> str:
        """``"12 warnings (statsmodels ValueWarning 10, pandas FutureWarning
        2) in DIR/warnings.log"``, or ``""`` if there was none."""
        if not self.total:
            return ""
        parts = ", ".join(f"{p} {c} {n}" for (p, c), n in
                          sorted(self.counts.items(), key=lambda kv: -kv[1]))
        return f"{self.total} warning(s) ({parts}) in {self.path}"

    def write(self) -> None:
        if not self.total:
            return
        head = [f"{n:6d}  {p} {c}" for (p, c), n in
                sorted(self.counts.items(), key=lambda kv: -kv[1])]
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.path.write_text("\n".join(
            [f"{self.total} warning(s) by source and category:", *head, "",
             *self.lines, ""]))


@contextlib.contextmanager
def captured_warnings(path: str | Path) -> Iterator[WarningLog]:
    """Record every Python warning raised in this process within the block
    into ``path`` (written on exit, only if there was one; a file of an
    earlier run at ``path`` is removed first)."""
    log = WarningLog(Path(path))
    log.path.unlink(missing_ok=True)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            yield log
        finally:
            for w in caught:
                key = (_package(w.filename), w.category.__name__)
                log.counts[key] += 1
                msg = " ".join(str(w.message).split())
                log.lines.append(f"{key[0]} {key[1]}: {msg} "
                                 f"({w.filename}:{w.lineno})")
            log.write()
