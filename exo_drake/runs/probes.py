"""The processes ``exo-drake bench`` measures in: a trial's peak memory and
a new worker's start, each a fresh ``python -m exo_drake.runs.probes``.
This module imports what a trial imports and nothing more (not numba:
with the ahead-of-time kernels a trial runs without it,
:mod:`exo_drake.dynamics.jit`)."""

from __future__ import annotations

import contextlib
import json
import resource
import sys
import time

import numpy as np

from exo_drake.config.scenario import load_scenario
from exo_drake.dynamics import jit
from exo_drake.runs.simulation import build_simulation, run_simulation


def peak_rss_mb() -> float:
    """This process's peak resident memory [MB]: ``VmHWM`` of
    ``/proc/self/status``, the high-water mark of this process image.
    (``getrusage``'s ``ru_maxrss`` is not that for a child: Linux carries
    the peak of the image an ``exec`` replaces into it, so a process that
    ``subprocess`` starts reports at least its parent's resident size.)
    Without ``/proc``: ``ru_maxrss`` (kB on Linux, bytes on macOS)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    r = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return r / 1024.0 ** (2 if sys.platform == "darwin" else 1)


def rss_main(duration: float, out_dir: str) -> None:
    """Simulate the default scenario for ``duration`` s into ``out_dir``;
    print the peak memory, the log's size and which kernels ran."""
    scenario = load_scenario(None, [f"duration={duration}"])
    res = run_simulation(scenario, out_dir=out_dir)
    log_entries = sum(int(np.asarray(v).size) for v in res.log.values())
    print(json.dumps({"peak_rss_mb": peak_rss_mb(),
                      "log_values": log_entries,
                      "sim_time": float(res.metrics.get("duration", duration)),
                      "kernels": jit.MODE,
                      "numba_imported": "numba" in sys.modules}))


def worker_start_main() -> None:
    """What a new worker does before its first trial: import the package
    and build the closed loops of the protocol's controllers (WECC; the
    simplified controller; no-drive builds WECC as observer), loading or
    compiling their kernels. Prints the seconds and how many of the
    package's functions numba compiled (its ``numba:compile`` events; a
    load from the cache has none; none with the ahead-of-time kernels)."""
    t0 = time.perf_counter()
    recording = contextlib.nullcontext(None)
    if jit.MODE == "jit":
        # Here only: numba is imported where it compiles, not with the
        # ahead-of-time kernels.
        from numba.core import event  # noqa: PLC0415
        recording = event.install_recorder("numba:compile")
    with recording as rec:
        for ctrl in ("wecc", "simplified"):
            build_simulation(load_scenario(None, [f"controller={ctrl}"]))
    compiled = 0 if rec is None else sum(
        1 for _, e in rec.buffer if e.is_start and getattr(
            e.data["dispatcher"].py_func, "__module__", "").startswith(
                "exo_drake."))
    print(json.dumps({"build_s": time.perf_counter() - t0,
                      "compiled": compiled, "kernels": jit.MODE}))


if __name__ == "__main__":   # python -m exo_drake.runs.probes rss DUR DIR
    if len(sys.argv) == 4 and sys.argv[1] == "rss":
        rss_main(float(sys.argv[2]), sys.argv[3])
    elif sys.argv[1:] == ["worker-start"]:
        worker_start_main()
    else:
        sys.exit("usage: python -m exo_drake.runs.probes rss DURATION DIR | "
                 "worker-start")
