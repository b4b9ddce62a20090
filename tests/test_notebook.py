"""examples/wecc_vs_simplified.ipynb runs headless (nbclient, a fresh
ipykernel) with 5 s per simulated run, so it cannot rot: every cell
executes without error, Fig. 5 and Fig. 12 are drawn for both controllers
and the LCM log the notebook records is read back.

5 s is the shortest run with a whole gait cycle (right heel strikes at
1.6 s and 4.6 s with the default 1.5 s step time); runs shorter than 10 s
discard no start-up (logs.metrics.auto_discard). Measured 41 s alone on
the shared 2-core machine at a load of 9 (three simulations in the
kernel), 114 s inside the whole suite with ``-n 2``: marked slow."""

from __future__ import annotations

from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

NOTEBOOK = Path(__file__).resolve().parents[1] / "examples" / "wecc_vs_simplified.ipynb"

pytestmark = pytest.mark.slow


def _text(cell) -> str:
    return "".join(o.get("text", "") for o in cell.get("outputs", [])
                   if o.get("output_type") == "stream")


def test_notebook_runs_headless(tmp_path, monkeypatch):
    nb = nbformat.read(NOTEBOOK, as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert len(code) <= 5  # the main path in five cells
    monkeypatch.setenv("EXO_DRAKE_NOTEBOOK_DURATION", "5")
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "1")
    monkeypatch.setenv("TMPDIR", str(tmp_path))  # the runs' temporary folders
    client = nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                                     resources={"metadata": {"path": str(tmp_path)}})
    client.execute()
    runs, frame, figs, lcm = (_text(c) for c in code[1:])
    # both runs report their whole-cycle interaction torque (>= 1 cycle)
    assert runs.count("hip") == 2 and "None" not in runs, runs
    assert "wecc/transparent" in runs and "simplified/transparent" in runs
    assert "gait cycles" in frame and "0 gait cycles" not in frame
    images = [o for o in code[3]["outputs"] if "image/png" in o.get("data", {})]
    assert len(images) == 2  # Fig. 5 and Fig. 12
    fig_dirs = list(tmp_path.rglob("fig5_transparency.png"))
    assert len(fig_dirs) == 1
    assert (fig_dirs[0].parent / "fig12_joint_positions.png").is_file()
    # 2 s at 333 Hz in lockstep: 667 statuses, each answered by one command
    assert "667 statuses, 667 commands" in lcm, lcm
