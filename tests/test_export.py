"""`exo-drake export` and exo_drake.api.export: the OpenSim storage files
read back by a hand parse of OpenSim's header spec, the tidy per-cycle
table by pandas (CSV) and pyarrow (Parquet), each against the log."""

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

import exo_drake.api as exo
from exo_drake.cli.main import main
from exo_drake.config.scenario import load_scenario, scenario_to_yaml
from exo_drake.experiments.protocol.export import TIDY_COLUMNS, export_folder
from exo_drake.logs.cycle_tables import cycle_table
from exo_drake.logs.opensim import write_storage
from exo_drake.logs.synthetic import Levels, synthetic_log
from exo_drake.runs.run_folder import save_npz


def read_opensim(path):
    """OpenSim's Storage format by hand: header lines up to ``endheader``
    (``key=value`` pairs among them), one tab-separated label line, then
    tab-separated numbers."""
    lines = path.read_text().split("\n")
    end = lines.index("endheader")
    header = {}
    for line in lines[1:end]:
        if "=" in line:
            k, v = line.split("=", 1)
            header[k] = v
    labels = lines[end + 1].split("\t")
    rows = [ln.split("\t") for ln in lines[end + 2:] if ln]
    data = np.array([[float(x) for x in r] for r in rows])
    return lines[0], header, labels, data


@pytest.fixture(scope="module")
def experiment(tmp_path_factory):
    """An experiment-shaped folder: two conditions x two trials of
    synthetic 14 s walking logs (no ankle, no felt torque), each a run
    folder with its scenario."""
    root = tmp_path_factory.mktemp("exp")
    logs = {}
    for cond, controller, level in (("wecc", "wecc", 6.0),
                                    ("simplified", "simplified", 12.0)):
        for k in (1, 2):
            lv = Levels(tau_true={"hip": (level + k, 4.0), "knee": (5.0, 2.0)})
            log, _ = synthetic_log(duration=14.0, levels=lv, seed=k)
            log["tau_int_estimate_wb"] = 0.8 * log["tau_int_true"]
            d = root / "trials" / "transparency" / cond / "mean" / f"trial{k}"
            d.mkdir(parents=True)
            save_npz(d / "log.npz", log)
            sc = load_scenario(None, [f"controller={controller}"])
            (d / "scenario.yaml").write_text(scenario_to_yaml(sc))
            logs[(cond, k)] = log
    return root, logs


def test_mot_and_sto_follow_opensims_header_and_hold_the_log(experiment,
                                                             tmp_path):
    root, logs = experiment
    r = export_folder(root, tmp_path / "out")
    assert set(r.storage) == {f"transparency_{c}_mean_trial{k}"
                              for c in ("wecc", "simplified") for k in (1, 2)}
    log = logs[("wecc", 2)]
    files = r.storage["transparency_wecc_mean_trial2"]
    name, h, labels, data = read_opensim(files["mot"])
    assert name == "transparency_wecc_mean_trial2_coordinates"
    assert h["version"] == "1" and h["inDegrees"] == "yes"
    assert int(h["nRows"]) == data.shape[0] == len(log["t"])
    assert int(h["nColumns"]) == len(labels) == data.shape[1]
    assert labels[0] == "time"
    np.testing.assert_allclose(data[:, 0], log["t"], rtol=1e-7, atol=1e-9)
    # the exo's left knee, degrees (%.8g: 8 significant digits)
    k = labels.index("exo_knee_angle_l")
    np.testing.assert_allclose(data[:, k], np.degrees(log["q"][:, 2]),
                               rtol=1e-7, atol=1e-7)
    name, h, labels, data = read_opensim(files["sto"])
    assert h["inDegrees"] == "no" and int(h["nColumns"]) == len(labels)
    for prefix, key in (("tau_int_true", "tau_int_true"),
                        ("tau_int_estimate", "tau_int_estimate"),
                        ("tau_int_paper_basis", "tau_int_estimate_wb")):
        c = labels.index(f"{prefix}_hip_flexion_r")
        np.testing.assert_allclose(data[:, c], log[key][:, 3], rtol=1e-7,
                                   atol=1e-7)
    assert not any(lb.startswith("tau_int_felt") for lb in labels)  # not logged


def test_tidy_table_reads_back_with_pandas_and_pyarrow(experiment, tmp_path):
    root, logs = experiment
    r = export_folder(root, tmp_path / "out")
    csv = pd.read_csv(r.files["csv"])
    parquet = pq.read_table(r.files["parquet"]).to_pandas()
    assert list(csv.columns) == list(TIDY_COLUMNS) == list(parquet.columns)
    pd.testing.assert_frame_equal(csv, parquet, check_dtype=False)
    # one row per trial, leg, cycle, joint and phase
    key = ["condition", "subject", "trial", "leg", "cycle", "joint", "phase"]
    assert not csv.duplicated(key).any()
    assert set(csv["condition"]) == {"wecc", "simplified"}
    assert set(csv["trial"]) == {1, 2} and set(csv["phase"]) == {
        "stance", "swing", "whole"}
    # the values are the log's per-cycle means (cycle_tables.cycle_table)
    ref = cycle_table(logs[("simplified", 1)], 71.6, discard_s=5.0)
    got = csv[(csv.condition == "simplified") & (csv.trial == 1)]
    assert len(got) == len(ref)
    np.testing.assert_allclose(got["true_nm_per_kg"], ref["tau_true"], rtol=1e-12)
    np.testing.assert_allclose(got["estimated_nm_per_kg"], ref["tau_est"],
                               rtol=1e-12)
    np.testing.assert_allclose(got["paper_basis_nm_per_kg"],
                               0.8 * ref["tau_true"], rtol=1e-9)
    assert got["felt_nm_per_kg"].isna().all()   # no felt torque logged


def test_cli_and_api_export_the_same(experiment, tmp_path, capsys):
    root, _ = experiment
    assert main(["export", str(root), "--out", str(tmp_path / "cli")]) == 0
    out = capsys.readouterr().out
    assert "per-cycle table:" in out and "of 4 trial(s)" in out
    r = exo.export(root, tmp_path / "api")
    a = pd.read_csv(tmp_path / "cli" / "cycles.csv")
    b = pd.read_csv(r.files["csv"])
    pd.testing.assert_frame_equal(a, b)


def test_export_of_a_folder_without_runs_is_a_one_line_error(tmp_path):
    with pytest.raises(SystemExit, match=r"exo-drake export: error: FOLDER: .*"
                                         r"no run folder"):
        main(["export", str(tmp_path)])
    with pytest.raises(SystemExit, match="is not a folder"):
        main(["export", str(tmp_path / "missing")])


def test_storage_labels_must_be_one_word(tmp_path):
    df = pd.DataFrame({"time": [0.0], "a b": [1.0]})
    with pytest.raises(ValueError, match="column label 'a b'"):
        write_storage(tmp_path / "x.sto", df, in_degrees=False)
    with pytest.raises(ValueError, match="first column must be 'time'"):
        write_storage(tmp_path / "x.sto", df[["a b"]], in_degrees=False)
