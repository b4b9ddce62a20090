"""A trial process imports only what it runs (issue 27): ``exo-drake
simulate`` (and the bench's trial, an experiment's simulation) builds the
closed loop, simulates, writes its run folder and ``metrics.json`` without
loading the analysis stack -- pandas (≈ 60 MB resident, the protocol's
tables), statsmodels (the statistics), Dask (the experiment's executor),
matplotlib's plotting (the figures). Two pieces stay, for a measured reason
(docs/performance.md, "Lean trial processes"): ``scipy.signal`` (the
controller's Butterworth design and the metrics' zero-phase filter) and
the ``matplotlib`` package itself, which Drake's ``pydrake.visualization``
imports with the ``VisualizationConfig`` the scenario embeds."""

import subprocess
import sys

ANALYSIS = ("pandas", "statsmodels", "dask", "distributed",
            "matplotlib.pyplot", "matplotlib.figure", "pyarrow")


def test_a_simulation_run_imports_none_of_the_analysis_stack(tmp_path):
    code = (
        "import sys\n"
        "from exo_drake.cli.main import main\n"
        f"rc = main(['simulate', '--duration', '0.2', '--out', {str(tmp_path / 'run')!r}, '-q'])\n"
        "assert rc == 0, rc\n"
        f"print('LOADED', sorted(set(sys.modules) & set({ANALYSIS!r})))\n"
        "print('SIGNAL', 'scipy.signal' in sys.modules, 'matplotlib' in sys.modules)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    lines = r.stdout.strip().splitlines()
    assert lines[-2] == "LOADED []"
    # What stays (the module docstring): if one goes, update the docs.
    assert lines[-1] == "SIGNAL True True"
    assert (tmp_path / "run" / "metrics.json").exists()
