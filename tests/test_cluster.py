"""Trials on Dask (exo_drake.runs.cluster): what crosses the wire, the
same metrics on a 2-worker LocalCluster as with --jobs 1, and Ctrl-C of
`exo-drake experiment` (finished trials reported, running ones stopped
with their log written, no worker process left)."""

import json
import os
import pickle
import pickletools
import signal
import subprocess
import sys
import time
from pathlib import Path

import cloudpickle
import dask
import psutil
import pytest

from exo_drake.runs.cluster import (QUIET_WORKERS, TaskResult, dask_client,
                                    run_tasks)
from exo_drake.experiments.protocol.options import ExperimentConfig
from exo_drake.experiments.protocol.experiment import (plan_trials,
                                                       run_planned, run_task)
from exo_drake.runs.workers import worker_memory_limit


def _modules(blob: bytes) -> set[str]:
    """The modules a pickle refers to (GLOBAL / STACK_GLOBAL opcodes)."""
    mods, strings = set(), []
    for op, arg, _ in pickletools.genops(blob):
        if op.name in ("SHORT_BINUNICODE", "BINUNICODE", "UNICODE"):
            strings.append(arg)
        elif op.name == "GLOBAL":
            mods.add(arg.split(" ")[0])
        elif op.name == "STACK_GLOBAL":
            mods.add(strings[-2])
    return mods


def _no_drake(obj) -> set[str]:
    mods = _modules(pickle.dumps(obj)) | _modules(cloudpickle.dumps(obj))
    return {m for m in mods if m.split(".")[0] in ("pydrake", "drake")}


def _two_trials(out: Path, duration: float = 2.0):
    cfg = ExperimentConfig(subjects=1, trials=1, duration=duration)
    return plan_trials(cfg, out)[1:]  # simplified, WECC


def _metrics(trial) -> dict:
    m = json.loads((Path(trial.out_dir) / "metrics.json").read_text())
    m.pop("realtime_factor")  # wall-clock dependent
    return m


@pytest.mark.slow  # closed-loop simulations
def test_two_workers_match_one_bit_for_bit_and_nothing_of_drake_is_pickled(
        tmp_path):
    """Each trial is deterministic in its seeded scenario, so where it runs
    must not change a bit of its metrics; the submitted tasks and the
    function are plain Python (the scenario dataclass, folders, numbers),
    and so is what comes back."""
    one = _two_trials(tmp_path / "one")
    two = _two_trials(tmp_path / "two")
    for spec in one:
        assert _no_drake(spec) == set(), spec.key
    assert _no_drake(run_task) == set()
    r1 = run_planned(tmp_path / "one", one, jobs=1)
    r2 = run_planned(tmp_path / "two", two, jobs=2)
    assert r2.results["run"]["jobs"] == 2
    for a, b in zip(one, two):
        assert r1.outcomes[a.key].status == "ok", r1.outcomes[a.key]
        assert r2.outcomes[b.key].status == "ok", r2.outcomes[b.key]
        ma, mb = _metrics(a), _metrics(b)
        assert ma["duration_s"] == pytest.approx(2.0)
        assert ma == mb, a.key  # exact equality, floats included
        assert _no_drake(r2.outcomes[b.key]) == set()
    # Dask's logs are in the run folder, not on the terminal
    assert (tmp_path / "two" / "dask.log").is_file()
    assert list((tmp_path / "two").glob("dask-worker-*.log"))


def _boom(task):
    if task == "bad":
        raise RuntimeError("bad task")
    return task * 2


@pytest.mark.slow  # a Dask cluster
def test_a_failing_task_is_reported_and_the_others_finish(tmp_path):
    with dask_client(jobs=2, log_dir=tmp_path) as client:
        res, interrupted = run_tasks(client, [1, "bad", 3], _boom, key=str,
                                     progress=False)
    assert not interrupted
    assert res["1"] == TaskResult("ok", 2) and res["3"].value == 6
    assert res["bad"].status == "error"
    assert res["bad"].error == "RuntimeError: bad task"
    assert "_boom" in res["bad"].traceback
    # the workers got the quiet intervals (runs/cluster.py, QUIET_WORKERS):
    # no profiler sampling the task's thread every 10 ms
    with dask_client(jobs=1, log_dir=tmp_path / "quiet") as client:
        seen = client.run(lambda: {k: dask.config.get(k)
                                   for k in QUIET_WORKERS})
        profiling = client.run(
            lambda dask_worker: dask_worker.periodic_callbacks.get("profile"))
    assert list(seen.values()) == [QUIET_WORKERS]
    assert list(profiling.values()) == [None]


def test_worker_memory_limit():
    gib = 2 ** 30
    # 2 GiB a worker on the 24 GiB machine: 4x the measured 0.385 GB peak
    assert worker_memory_limit(2, memory_gb=20.0) == 2 * gib
    # an equal share when memory is short, never under the 0.5 GB budget
    assert worker_memory_limit(4, memory_gb=4.0) == 1 * gib
    assert worker_memory_limit(8, memory_gb=2.0) == gib // 2


@pytest.mark.slow  # closed-loop simulations
def test_ctrl_c_stops_cleanly_and_keeps_partial_trials(tmp_path):
    """3 trials on 2 workers, Ctrl-C as a terminal sends it (SIGINT to the
    whole process group: the workers must ignore it, the main process stops
    them; SIGTERM of the main process takes the same path) once both
    running trials have written their first log checkpoint (10 s
    simulated): exit 130, the third trial
    cancelled, the two running ones interrupted with their log to the stop
    written (more than the 10 s checkpoint, less than the 60 s asked), the
    report written, no worker process left behind."""
    out = tmp_path / "out"
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    proc = subprocess.Popen(
        [sys.executable, "-m", "exo_drake.cli.main", "experiment", "transparency",
         "--subjects", "1", "--trials", "1", "--duration", "60", "--jobs",
         "2", "--no-progress", "--out", str(out)],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        start_new_session=True,
        # SIGINT at its default in the child: a suite run as a shell's
        # background job ignores it, and an ignored signal is inherited
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    trials = out / "trials" / "transparency"
    try:
        deadline = time.monotonic() + 600
        while len(list(trials.glob("*/mean/trial1/log.npz"))) < 2:
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "no checkpoint in 600 s"
            time.sleep(0.5)
        children = psutil.Process(proc.pid).children(recursive=True)
        assert len(children) >= 2  # the two workers (and Dask's helpers)
        os.killpg(proc.pid, signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=180)
    finally:
        if proc.poll() is None:  # a failed check: leave nothing running
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "distributed" not in stderr, stderr
    res = json.loads((out / "results.json").read_text())
    assert res["run"]["interrupted"] is True
    status = {t["condition"]: t["status"] for t in res["tasks"]}
    assert status == {"no-drive": "interrupted", "simplified": "interrupted",
                      "wecc": "cancelled", "wecc-closed-chain": "cancelled"}, \
        status
    for t in res["tasks"][:2]:
        m = json.loads((Path(t["out_dir"]) / "metrics.json").read_text())
        assert m["interrupted"] is True and 10.0 <= m["duration_s"] < 60.0, m
    assert "Interrupted" in (out / "report.md").read_text()
    time.sleep(1.0)
    alive = [p for p in children if p.is_running()
             and p.status() != psutil.STATUS_ZOMBIE]
    assert alive == [], alive
