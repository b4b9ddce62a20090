"""`exo-drake tune` (exo_drake/experiments/batch/tune.py): its one-line option
errors, and a one-mass tuning on a 2-worker LocalCluster that brackets the
single-stance thigh mass, writes its report and resumes without a walk."""

import contextlib
import json
import math

import pandas as pd
import pytest

import exo_drake.experiments.batch.tune as tune
from exo_drake.cli.main import main
from exo_drake.experiments.batch.tune import TuneConfig, run_tune


@pytest.mark.parametrize("argv,names", [
    (["--lowest", "0"], ["--lowest", "[0.01, 0.9]"]),
    (["--margin", "0.5"], ["--margin", "[1, 3]"]),
    (["--steps", "0"], ["--steps", "1..12"]),
    (["--subjects", "mean,bob"], ["--subjects", "light, mean, heavy"]),
    (["--duration", "1"], ["--duration", "[3, 600]"]),
    (["--set", "params.virtual_mass_single.thigh=0.3"], ["what tune varies"]),
    (["--set", "subject=light"], ["--subjects"]),
    (["--jobs", "0"], ["--jobs", ">= 1"]),
])
def test_bad_options_give_one_line(tmp_path, capsys, argv, names):
    assert main(["tune", "--out", str(tmp_path / "o"), "--quiet", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith(
        "exo-drake tune: error:"), err
    for n in names:
        assert n in err, (n, err)
    assert not (tmp_path / "o" / "report.md").exists()


@pytest.mark.slow
def test_one_mass_tuning_brackets_the_thigh_and_resumes(tmp_path):
    cfg = TuneConfig(masses=("single.thigh",), subjects=("mean",), steps=1,
                     duration=4.0, jobs=2, progress=False)
    r = run_tune(cfg, tmp_path)
    # Round 0: Table IV (0.7 kg) is stable and 0.1x (0.07 kg) is not
    # (measured on 5 s walks: 40 % of the command's power above 30 Hz,
    # 40 % of the ticks jumping > 20 Nm, 57 % at the limit); round 1 tries
    # the geometric mean, 0.316x = 0.221 kg: chatter (68 % above 30 Hz).
    assert r.baseline_stable is True
    b = r.brackets["single.thigh"]
    assert b.history == [(1.0, True), (0.1, False),
                         (pytest.approx(0.1 ** 0.5), False)]
    assert r.minimum("single.thigh") == pytest.approx(0.7)
    assert b.unstable == pytest.approx(0.1 ** 0.5)
    # Nothing lowered: the tuned set is Table IV, not walked again.
    assert r.tuned_scales == {"single.thigh": 1.0} and r.tuned_stable is True
    assert r.final_scales == r.tuned_scales and r.final_stable is True
    assert r.joint_history == []      # no joint step: the tuned set is stable
    assert r.n_run == 3
    low = next(e for e in r.evaluations if e.point == "single.thigh=0.1")
    assert {"chatter", "jumps"} <= set(low.stability["tripped"])
    summary = json.loads((tmp_path / "tune_result.json").read_text())
    assert summary["brackets_kg"]["single.thigh"]["stable"] == pytest.approx(0.7)
    df = pd.read_csv(tmp_path / "results.csv")
    assert len(df) == 3 and set(df.status) == {"ok"}
    assert df["mass_kg.single.thigh"].round(4).tolist() == [0.7, 0.07, 0.2214]
    assert (tmp_path / "fig_boundary.png").stat().st_size > 10_000
    assert "| single.thigh | 0.7 | 0.221 | 0.7 | 1.00 | 0.7 | 0.7 |" in (
        tmp_path / "report.md").read_text()
    # The same tuning again: every walk is found finished, none is run.
    r2 = run_tune(cfg, tmp_path)
    assert r2.n_run == 0 and r2.brackets["single.thigh"].history == b.history
    # Other options into the same folder are refused.
    with pytest.raises(ValueError, match="holds another tuning"):
        run_tune(TuneConfig(masses=("single.thigh",), subjects=("mean",),
                            steps=2, duration=4.0, progress=False), tmp_path)


def test_the_joint_step_backs_an_unstable_tuned_set_off(tmp_path, monkeypatch):
    """The algorithm without simulation: a stand-in verdict, stable when
    every scale is >= 0.3 and their product >= 0.4. Alone, each mass is
    stable down to 0.4 (the bisection from 0.1 in log scale reaches
    10^-0.375 = 0.4217); both at 1.25 x 0.4217 = 0.527 have a product
    0.278: unstable together. The joint step m^(1-t) needs
    (1 - t) ln 0.278 >= ln 0.4, t >= 0.284: bisection t = 0.5 (stable),
    0.25 (not), 0.375, 0.3125 (stable) -> final 0.527^0.6875 = 0.644."""
    def fake_run(self, evaluations, client, desc):
        for e in evaluations:
            s = [e.scales.get(m, 1.0) for m in tune.MASSES]
            ok = min(s) >= 0.3 and math.prod(s) >= 0.4
            e.stability = {"stable": ok, "tripped": [] if ok else ["chatter"],
                           "worst_ratio": 0.5 if ok else 2.0}
            e.metrics = {"stability": e.stability}
            e.status = "ok"
        return False

    monkeypatch.setattr(tune.Tuner, "run", fake_run)
    monkeypatch.setattr(tune, "dask_client",
                        lambda **kw: contextlib.nullcontext(None))
    cfg = TuneConfig(masses=("single.thigh", "single.shank"),
                     subjects=("mean",), steps=4, progress=False)
    r = run_tune(cfg, tmp_path)
    lo = 10 ** -0.375
    for m in cfg.masses:
        assert r.brackets[m].stable == pytest.approx(lo)
    assert r.tuned_stable is False
    assert [t for t, _ in r.joint_history] == [0.5, 0.25, 0.375, 0.3125]
    assert [ok for _, ok in r.joint_history] == [True, False, True, True]
    for m in cfg.masses:
        assert r.final_scales[m] == pytest.approx((1.25 * lo) ** 0.6875)
    assert r.final_stable is True
    summary = json.loads((tmp_path / "tune_result.json").read_text())
    assert summary["final_point"] == "joint_t=0.3125"
    assert summary["final_kg"]["single.thigh"] == pytest.approx(
        0.7 * (1.25 * lo) ** 0.6875)
