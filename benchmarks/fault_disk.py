"""A full disk and a killed experiment: what is left on disk, and the rerun.

    python benchmarks/fault_disk.py [tiny-fs] [kill-experiment] [--json FILE]

- ``tiny-fs`` (needs root: it mounts tmpfs file systems): ``exo-drake
  simulate --duration 2`` and ``exo-drake sim-hardware --lockstep
  --duration 2`` into a run folder on a file system of N kB, N swept
  finely around the size of their outputs (a 2 s run writes about 300 kB,
  520 kB with ``exo.lcmlog``). Per run: which files are there, whether each
  is readable (scenario.yaml loads, every array of log.npz loads,
  metrics.json parses, exo.lcmlog has no truncated event), whether the
  folder *looks complete* (every file a finished run has, and the
  ``complete`` marker of the run folder where the code writes one) while
  a file is not readable, and whether the error names the file that could
  not be written (``complete.json``, :func:`~exo_drake.runs.run_folder.
  is_complete`, where the code writes one);
- ``kill-experiment``: ``exo-drake experiment transparency --subjects 1
  --trials 2 --duration 6 --jobs 2`` killed with SIGKILL (its whole process
  group: the main process and its Dask workers, as the OOM killer or a lost
  node would) once two trial folders hold metrics.json, then the same
  command again into the same ``--out``; its exit code and message, how
  many trials it ran, and whether its report equals an uninterrupted run's
  (results.json without the wall-clock fields, report.md without the
  timing lines).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from exo_drake.hardware.lcm_log import read_log
from cases import run_cases
from cli_module import CLI

try:
    from exo_drake.config.scenario import load_scenario
except ImportError:  # the code before the layout step
    from exo_drake.station.scenario import load_scenario  # noqa: F401
try:
    from exo_drake.runs.run_folder import is_complete
except ImportError:  # before run folders were marked complete
    def is_complete(folder) -> bool:
        return False

RUN_FILES = {"simulate": ("scenario.yaml", "log.npz", "metrics.json"),
             "lockstep": ("scenario.yaml", "log.npz", "metrics.json",
                          "exo.lcmlog")}
COMMANDS = {"simulate": ["simulate", "--duration", "2"],
            "lockstep": ["sim-hardware", "--lockstep", "--duration", "2"]}
SIZES_KB = {"simulate": (16, 128, 256, 288, 292, 296, 300, 304, 308, 312,
                         320, 400),
            "lockstep": (16, 128, 256, 400, 504, 512, 516, 520, 524, 528,
                         536, 600)}


def _exo(args, **kw):
    return subprocess.run([sys.executable, "-m", CLI, *args],
                          capture_output=True, text=True, **kw)


def readable(path: Path) -> bool:
    """Whether a run file can be read back whole."""
    try:
        if path.name == "scenario.yaml":
            load_scenario(path)
        elif path.suffix == ".npz":
            with np.load(path) as f:
                for k in f.files:
                    f[k]
        elif path.suffix == ".json":
            json.loads(path.read_text())
        elif path.suffix == ".lcmlog":
            r = read_log(path)
            return r.skipped_bytes == 0 and len(r.events) > 0
        return True
    except Exception:
        return False


def _mount(size_kb: int, where: Path) -> None:
    where.mkdir(parents=True, exist_ok=True)
    subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size_kb}k",
                    "tmpfs", str(where)], check=True)


def _umount(where: Path) -> None:
    subprocess.run(["umount", str(where)], check=True)


def tiny_fs(tmp: Path) -> dict:
    out = {}
    for cmd, sizes in SIZES_KB.items():
        rows = []
        for kb in sizes:
            mnt = tmp / f"{cmd}-{kb}"
            _mount(kb, mnt)
            try:
                run = mnt / "run"
                p = _exo([*COMMANDS[cmd], "--out", str(run)], timeout=900)
                files = sorted(f.name for f in run.iterdir()) \
                    if run.is_dir() else []
                bad = [f for f in RUN_FILES[cmd] if (run / f).exists()
                       and not readable(run / f)]
                looks = all((run / f).exists() for f in RUN_FILES[cmd])
                marker = is_complete(run)
                err = p.stderr.strip().splitlines()
                last = err[-1] if err else ""
                names = re.findall(r"([\w.]+\.(?:npz|json|yaml|lcmlog))", last)
                rows.append({
                    "kb": kb, "returncode": p.returncode, "files": files,
                    "unreadable": bad,
                    "looks_complete_but_is_not": bool((looks or marker)
                                                      and bad),
                    "marked_complete": marker,
                    "error_lines": len(err), "traceback": "Traceback"
                    in p.stderr, "error_names_file": bool(names),
                    "error": last[-200:]})
            finally:
                _umount(mnt)
        out[cmd] = rows
        out[cmd + "_summary"] = {
            "runs": len(rows),
            "failed": sum(r["returncode"] != 0 for r in rows),
            "looks_complete_but_is_not": sum(r["looks_complete_but_is_not"]
                                             for r in rows),
            "unreadable_files_left": sum(len(r["unreadable"]) for r in rows),
            "failed_without_naming_file": sum(
                r["returncode"] != 0 and not r["error_names_file"]
                for r in rows),
            "tracebacks": sum(r["traceback"] for r in rows)}
    return out


EXPERIMENT = ["experiment", "transparency", "--subjects", "1", "--trials", "2",
              "--duration", "6", "--jobs", "2", "--quiet"]
_TIMING = re.compile(r"wall|realtime_factor|real-time|finished in|"
                     r"min with|Command:|command", re.I)


def _comparable(out: Path) -> tuple[dict, list[str]]:
    """results.json and report.md without what differs between any two runs:
    wall times, real-time factors, the command line, the output folder."""
    res = json.loads((out / "results.json").read_text())

    def strip(x):
        if isinstance(x, dict):
            return {k: strip(v) for k, v in x.items()
                    if not _TIMING.search(k) and k not in ("out_dir",)}
        if isinstance(x, list):
            return [strip(v) for v in x]
        return x
    md = []
    for ln in (out / "report.md").read_text().splitlines():
        if _TIMING.search(ln) or ln.startswith("resuming"):
            continue
        cells = ln.split("|")
        if len(cells) == 9 and cells[1].strip().startswith(
                ("transparency/", "haptic/", "friction/")):
            cells[5:7] = [" ", " "]      # the Runs table's wall, rtf
        md.append("|".join(cells))
    return strip(res), md


def kill_experiment(tmp: Path) -> dict:
    ref, out = tmp / "uninterrupted", tmp / "killed"
    t0 = time.perf_counter()
    p = _exo([*EXPERIMENT, "--out", str(ref)], timeout=1800)
    ref_wall = time.perf_counter() - t0
    assert p.returncode == 0, p.stderr[-2000:]
    proc = subprocess.Popen([sys.executable, "-m", CLI,
                             *EXPERIMENT, "--out", str(out)],
                            stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    end = time.monotonic() + 1800
    while time.monotonic() < end and proc.poll() is None:
        if len(list(out.glob("trials/**/metrics.json"))) >= 2:
            break
        time.sleep(0.2)
    done_at_kill = len(list(out.glob("trials/**/metrics.json")))
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    time.sleep(1.0)
    t0 = time.perf_counter()
    again = _exo([*EXPERIMENT, "--out", str(out)], timeout=1800)
    rerun_wall = time.perf_counter() - t0
    res = {"reference_wall_s": round(ref_wall, 1),
           "trial_folders_with_metrics_at_kill": done_at_kill,
           "rerun_returncode": again.returncode,
           "rerun_wall_s": round(rerun_wall, 1),
           "rerun_error": again.stderr.strip().splitlines()[-1][-300:]
           if again.stderr.strip() else ""}
    if again.returncode == 0:
        a, b = _comparable(ref), _comparable(out)
        res["results_json_equal"] = a[0] == b[0]
        res["report_md_equal"] = a[1] == b[1]
        if a[1] != b[1]:
            res["report_md_diff"] = [(x, y) for x, y in zip(a[1], b[1])
                                     if x != y][:5]
        ran = re.findall(r"(\d+) trial\(s\)", again.stderr)
        res["rerun_said"] = ran[:1]
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("faults", nargs="*", metavar="FAULT",
                    help="tiny-fs, kill-experiment (default: both)")
    ap.add_argument("--json", metavar="FILE")
    args = ap.parse_args(argv)
    fns = {"tiny-fs": tiny_fs, "kill-experiment": kill_experiment}
    bad = [a for a in args.faults if a not in fns]
    if bad:
        ap.error(f"unknown fault {bad[0]!r}")
    run_cases(args.faults or fns,
              lambda kind, tmp: {"fault": kind, **fns[kind](tmp)},
              prefix="fault", json_path=args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
