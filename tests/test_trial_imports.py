"""A trial process imports only what it runs (issue 27): ``exo-drake
simulate`` (and the bench's trial, an experiment's simulation) builds the
closed loop, simulates, writes its run folder and ``metrics.json`` without
loading the analysis stack -- pandas (≈ 60 MB resident, the protocol's
tables), statsmodels (the statistics), Dask (the experiment's executor),
matplotlib's plotting (the figures) -- nor ``scipy.signal`` (with
``scipy.stats``; logs/butterworth.py designs and applies the filters as it
does), nor ``scipy.interpolate``, ``scipy.optimize``, ``scipy.special`` or
``scipy.ndimage`` (station/periodic_spline.py and periodic_smoothing.py
make the person's reference as they do; a shipped subject's gait fit is
cached). One piece stays, for a measured reason (docs/performance.md, "Lean
trial processes"): the ``matplotlib`` package itself, which Drake's
``pydrake.visualization`` imports with the ``VisualizationConfig`` the
scenario embeds."""

import pickle
import subprocess
import sys

from exo_drake.experiments.protocol.experiment import (plan_friction,
                                                       plan_trials, run_task)
from exo_drake.experiments.protocol.options import ExperimentConfig
from exo_drake.runs.cluster import dask_client, run_tasks

ANALYSIS = ("pandas", "statsmodels", "dask", "distributed",
            "matplotlib.pyplot", "matplotlib.figure", "pyarrow")
SCIPY_LEFT_OUT = ("scipy.signal", "scipy.stats", "scipy.interpolate",
                  "scipy.optimize", "scipy.special", "scipy.ndimage")


def _run_fresh(code: str) -> list[str]:
    """``code`` in a fresh Python process (it must succeed): its output
    lines."""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    return r.stdout.strip().splitlines()


def test_a_simulation_run_imports_none_of_the_analysis_stack(tmp_path):
    code = (
        "import sys\n"
        "from exo_drake.cli.main import main\n"
        f"rc = main(['simulate', '--duration', '0.2', '--out', {str(tmp_path / 'run')!r}, '-q'])\n"
        "assert rc == 0, rc\n"
        f"print('LOADED', sorted(set(sys.modules) & set({ANALYSIS!r})))\n"
        "print('SCIPY', sorted(m for m in sys.modules if m.startswith("
        f"{SCIPY_LEFT_OUT!r})))\n"
        "print('SIGNAL', 'scipy.signal' in sys.modules, 'matplotlib' in sys.modules)\n")
    lines = _run_fresh(code)
    assert lines[-3] == "LOADED []"
    assert lines[-2] == "SCIPY []"
    # What stays (the module docstring): if one goes, update the docs.
    assert lines[-1] == "SIGNAL False True"
    assert (tmp_path / "run" / "metrics.json").exists()


WORKER_EXTRA = ("exo_drake.experiments.protocol.trial_analysis",
                "exo_drake.logs.cycle_tables",
                "exo_drake.experiments.friction.identification")


def test_an_experiment_worker_imports_none_of_the_analysis_stack(tmp_path):
    """What a Dask worker of ``exo-drake experiment`` receives -- the
    pickled ``run_task`` and its tasks, a walking trial and a friction
    chirp as the experiment plans them -- unpickled and run in a fresh
    process (as the worker does): both finish, and neither pandas (the
    report's tables), statsmodels, Dask, matplotlib's plotting nor the
    friction identification and the table-building modules are loaded.
    The trial's result is plain rows: the main process makes the tables."""
    cfg = ExperimentConfig(experiments=("transparency", "friction"),
                           subjects=1, trials=1, duration=2.0,
                           friction_amplitudes=(7.5,), friction_period=1.0
                           ).validate()
    trial = next(s for s in plan_trials(cfg, tmp_path)
                 if s.condition == "wecc")
    chirp = plan_friction(cfg, tmp_path)[0]
    blob = tmp_path / "tasks.pkl"
    blob.write_bytes(pickle.dumps((run_task, [trial, chirp])))
    code = (
        "import pickle, sys\n"
        f"fn, tasks = pickle.loads(open({str(blob)!r}, 'rb').read())\n"
        "outs = [fn(t) for t in tasks]\n"
        "assert [o.status for o in outs] == ['ok', 'ok'], "
        "[(o.error, o.traceback) for o in outs]\n"
        f"print('LOADED', sorted(set(sys.modules) & set({ANALYSIS + WORKER_EXTRA!r})))\n"
        "r = outs[0].analysis\n"
        "print('RESULT', type(r).__name__, "
        "type(getattr(r, 'cycle_rows', None)).__name__)\n")
    lines = _run_fresh(code)
    assert lines[-2] == "LOADED []"
    assert lines[-1] == "RESULT TrialResult list"   # rows, not a table


def test_a_dask_worker_of_an_experiment_loads_none_of_the_analysis_stack(
        tmp_path):
    """The same on a real worker of the experiment's LocalCluster: after a
    walking trial and a chirp ran through ``run_tasks`` as ``exo-drake
    experiment`` submits them, the worker process holds no pandas,
    statsmodels, matplotlib plotting, table-building or identification
    module (Dask and ``scipy.signal`` are the worker's own: loaded before
    any task)."""
    cfg = ExperimentConfig(experiments=("transparency", "friction"),
                           subjects=1, trials=1, duration=2.0,
                           friction_amplitudes=(7.5,), friction_period=1.0
                           ).validate()
    tasks = [next(s for s in plan_trials(cfg, tmp_path)
                  if s.condition == "simplified"),
             plan_friction(cfg, tmp_path)[0]]
    names = (*ANALYSIS, *WORKER_EXTRA)

    def loaded():  # runs on the worker (pickled by value: a local function)
        return sorted(set(sys.modules) & set(names))

    with dask_client(jobs=1, log_dir=tmp_path) as client:
        before = list(client.run(loaded).values())
        res, interrupted = run_tasks(client, tasks, run_task,
                                     key=lambda t: t.key, progress=False)
        after = list(client.run(loaded).values())
    assert not interrupted
    assert [r.value.status for r in res.values()] == ["ok", "ok"]
    assert before == [["dask", "distributed"]]
    assert after == before
