"""One task of ``exo-drake experiment`` as its Dask worker runs it: the
worker's import time and peak memory (issue 27).

    python benchmarks/worker_task.py [--duration 65] [--experiment transparency]
        [--condition wecc] [--chirp] [--json FILE]

This process plans the task as the experiment does (one trial of the
condition, subject ``mean``, ``--duration`` s; or with ``--chirp`` the first
chirp of the left leg, ``--duration`` s long) and pickles ``run_task`` with
it, as Dask sends them. A fresh process unpickles both -- the worker's
imports, timed -- and runs the task (simulation, run folder, per-trial
result), then reports its peak resident memory (``VmHWM``,
:func:`exo_drake.runs.probes.peak_rss_mb`, read after the task) and which
of the analysis stack's modules it holds. The fresh process's main module
is this file, whose top level imports only the standard library, as the
``exo-drake`` entry point's does for a spawned worker.
"""

from __future__ import annotations

import argparse
import json
import pickle
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ANALYSIS = ("pandas", "statsmodels", "matplotlib.pyplot", "dask",
            "distributed", "scipy.signal",
            "exo_drake.experiments.friction.identification")


def _child(blob: str) -> None:
    t0 = time.perf_counter()
    fn, task = pickle.loads(Path(blob).read_bytes())
    imports_s = time.perf_counter() - t0
    loaded_at_import = sorted(set(sys.modules) & set(ANALYSIS))
    out = fn(task)
    wall = time.perf_counter() - t0 - imports_s
    loaded = sorted(set(sys.modules) & set(ANALYSIS))
    from exo_drake.runs.probes import peak_rss_mb  # noqa: PLC0415 (after the task: not the worker's)
    print(json.dumps({"task": out.key, "status": out.status,
                      "error": out.error, "imports_s": imports_s,
                      "task_s": wall, "realtime_factor": out.realtime_factor,
                      "peak_rss_mb": peak_rss_mb(),
                      "loaded_at_import": loaded_at_import,
                      "loaded_after_task": loaded}))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=65.0)
    ap.add_argument("--experiment", default="transparency")
    ap.add_argument("--condition", default="wecc")
    ap.add_argument("--chirp", action="store_true")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        _child(args.child)
        return
    from exo_drake.experiments.protocol.experiment import (  # noqa: PLC0415
        plan_friction, plan_trials, run_task)
    from exo_drake.experiments.protocol.options import (  # noqa: PLC0415
        ExperimentConfig)
    with tempfile.TemporaryDirectory() as tmp:
        if args.chirp:
            cfg = ExperimentConfig(experiments=("friction",),
                                   friction_period=args.duration).validate()
            task = plan_friction(cfg, tmp)[0]
        else:
            cfg = ExperimentConfig(experiments=(args.experiment,), subjects=1,
                                   trials=1, duration=args.duration).validate()
            task = next(s for s in plan_trials(cfg, tmp)
                        if s.condition == args.condition)
        blob = Path(tmp) / "task.pkl"
        blob.write_bytes(pickle.dumps((run_task, task)))
        r = subprocess.run([sys.executable, __file__, "--child", str(blob)],
                           capture_output=True, text=True, check=False)
    if r.returncode != 0:
        raise SystemExit(r.stderr[-3000:])
    line = r.stdout.strip().splitlines()[-1]
    print(line)
    if args.json:
        args.json.write_text(line + "\n")


if __name__ == "__main__":
    main()
