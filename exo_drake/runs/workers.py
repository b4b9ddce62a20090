"""How many worker processes an experiment may start.

A trial worker holds Drake, the station, the compiled kernels and its log:
``exo-drake bench`` measured a peak of 385 MB for a 65 s trial (README), so
``WORKER_MEMORY_GB`` budgets 0.5 GB a worker. More workers than cores only
compete for them (the issue: ``--jobs 100`` started 27 workers using 10.4
GB on 2 cores).
"""

from __future__ import annotations

import os
from pathlib import Path

WORKER_MEMORY_GB = 0.5
# Dask's per-worker memory limit: 4x the budget, so a normal trial never
# comes near the nanny's pause (80 %) or restart (95 %) thresholds, while a
# runaway one is stopped (its task reported as failed) before it swaps the
# machine; at most an equal share of the available memory.
WORKER_MEMORY_LIMIT_GB = 2.0


def available_memory_gb() -> float | None:
    """Memory available to new processes [GB] (Linux ``MemAvailable``),
    ``None`` if unknown."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) / 2 ** 20
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE") / 2 ** 30
    except (ValueError, OSError, AttributeError):
        return None


def usable_cores() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def cap_jobs(jobs: int | None, *, cores: int | None = None,
             memory_gb: float | None = -1.0) -> tuple[int, str]:
    """(workers, note): ``jobs`` (``None``: one per core) capped by the
    cores and by the available memory at ``WORKER_MEMORY_GB`` a worker;
    the note says why when capped (``""`` otherwise)."""
    cores = usable_cores() if cores is None else cores
    mem = available_memory_gb() if memory_gb == -1.0 else memory_gb
    want = cores if jobs is None else int(jobs)
    n, reasons = want, []
    if n > cores:
        n = cores
        reasons.append(f"{cores} core(s)")
    if mem is not None:
        by_mem = max(1, int(mem // WORKER_MEMORY_GB))
        if n > by_mem:
            n = by_mem
            reasons.append(f"{mem:.1f} GB available at ~{WORKER_MEMORY_GB:g} "
                           "GB a worker")
    if n == want or jobs is None and not reasons:
        return n, ""
    return n, (f"--jobs {want} capped to {n} ({'; '.join(reasons)}): more "
               "workers than that only compete for the same cores and memory")


def worker_memory_limit(jobs: int, *, memory_gb: float | None = -1.0) -> int:
    """Memory limit of one Dask worker [bytes]: ``WORKER_MEMORY_LIMIT_GB``,
    or an equal share of the available memory among ``jobs`` workers if
    less, never under ``WORKER_MEMORY_GB``."""
    mem = available_memory_gb() if memory_gb == -1.0 else memory_gb
    gb = WORKER_MEMORY_LIMIT_GB
    if mem is not None:
        gb = max(WORKER_MEMORY_GB, min(gb, mem / max(1, int(jobs))))
    return int(gb * 2 ** 30)
