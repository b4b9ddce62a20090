"""The case loop the attack and fault benchmarks share: each case in its own
temporary folder, its result printed as one JSON line as it finishes, all of
them written to ``--json`` at the end."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path
from typing import Callable, Iterable


def run_cases(kinds: Iterable[str], run: Callable[[str, Path], dict], *,
              prefix: str, json_path: str | None) -> list[dict]:
    """``run(kind, folder)`` for each kind, in a fresh temporary folder
    ``<prefix>-<kind>-…``; returns the results (also printed, and written to
    ``json_path`` when given)."""
    results = []
    for kind in kinds:
        with tempfile.TemporaryDirectory(prefix=f"{prefix}-{kind}-") as tmp:
            r = run(kind, Path(tmp))
        results.append(r)
        print(json.dumps(r), flush=True)
    if json_path:
        Path(json_path).write_text(json.dumps(results, indent=1))
    return results
