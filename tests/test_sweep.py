"""`exo-drake sweep`: spec parsing and its one-line errors, the params.
overrides, and a 2-point sweep on a 2-worker LocalCluster (table, figure,
resume, and the physics of the swept field)."""

import json

import pandas as pd
import pytest
import yaml

from exo_drake.experiments.batch.sweep import (SweepConfig, SweepError,
                                               parse_grid, parse_random,
                                               plan_sweep)
from exo_drake.cli.main import main
from exo_drake.experiments.batch.protocol_sweep import plan_protocol_sweep
from exo_drake.config.params import load_params


def test_grid_forms():
    a = parse_grid("cuffs.thigh.stiffness=1000:20000:6")
    assert a.values == ("1000", "4800", "8600", "12400", "16200", "20000")
    assert parse_grid("person.joint_stiffness=0.5,2,6").values == ("0.5", "2", "6")
    assert parse_grid("controller=wecc,simplified").values == ("wecc", "simplified")
    assert parse_random("person.joint_stiffness=0.5:6") == (
        "person.joint_stiffness", 0.5, 6.0)


@pytest.mark.parametrize("flag,spec,names", [
    ("--grid", "cuffs.thigh.stiffness=1000:20000", ["FIELD=LO:HI:N"]),
    ("--grid", "cuffs.thigh.stiffness=1000:20000:1", ["N must be", "2.."]),
    ("--grid", "cuffs.thigh.stiffness=a:2:3", ["'a' is not a number"]),
    ("--grid", "cuffs.thigh.stiffness=5:2:3", ["LO must be < HI"]),
    ("--grid", "cuffs.thigh.stiffness", ["FIELD=LO:HI:N"]),
    ("--grid", "duration=1,2", ["duration is set by --duration"]),
    ("--random", "person.joint_stiffness=1", ["FIELD=LO:HI"]),
    # values are checked by the scenario's own override loader
    ("--grid", "cuffs.thigh.stiffness=-5,1000", ["cuffs.thigh.stiffness",
                                                 "(0, 1e+06]"]),
    ("--grid", "cuffs.thigh.stifness=1,2", ["stifness"]),
    ("--grid", "params.virtual_mass_single.thigh=-1,0.7",
     ["virtual_mass_single"]),
    ("--grid", "params.virtual_mas.thigh=1,2", ["virtual_mas", "unknown"]),
])
def test_bad_specs_give_one_line_naming_the_field(tmp_path, capsys, flag,
                                                  spec, names):
    assert main(["sweep", "--out", str(tmp_path / "o"), flag, spec,
                 "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith(
        "exo-drake sweep: error:"), err
    for n in names:
        assert n in err, (n, err)
    assert not (tmp_path / "o" / "results.csv").exists()


def test_random_sample_and_params_override(tmp_path):
    cfg = SweepConfig(random=("person.joint_stiffness=0.5:6",), samples=3,
                      seed=4, seeds=2, duration=2.0,
                      grid=("params.virtual_mass_single.thigh=0.5,0.7",))
    trials = plan_sweep(cfg, tmp_path)
    assert len(trials) == 2 * 3 * 2  # grid x samples x seeds
    ks = {t.scenario.person.joint_stiffness for t in trials}
    assert len(ks) == 3 and all(0.5 <= k <= 6 for k in ks)
    assert plan_sweep(cfg, tmp_path)[0].scenario == trials[0].scenario  # seeded
    # the same seeds at every point (common random numbers)
    assert {t.scenario.seed for t in trials if t.seed_index == 0} == {
        trials[0].scenario.seed}
    t = trials[0]
    assert t.values["params.virtual_mass_single.thigh"] == 0.5
    p = yaml.safe_load(open(t.scenario.params_file))
    assert p["virtual_mass_single"]["thigh"] == 0.5
    assert p["virtual_mass_double"]["thigh"] == 1.2  # the rest as the base


@pytest.mark.slow  # closed-loop simulations
def test_two_point_sweep_on_two_workers_resumes_and_follows_physics(tmp_path):
    """controller none: the drives get zero command whatever the gauges
    read, so gauge noise cannot change the motion -- the ground-truth
    interaction torque of the two points must agree to the last bit --
    while WECC's estimate (it observes the gauges) errs more: for noise n
    independent of the noiseless error e, E|e + n| >= |e| (Jensen), so the
    mean |estimate - truth| grows with 3 Nm gauge noise."""
    out = tmp_path / "sweep"
    argv = ["sweep", "--out", str(out), "--controller", "none",
            "--grid", "sensors.torque_noise_std=0,3", "--duration", "3",
            "--jobs", "2", "--no-progress"]
    assert main(argv) == 0
    df = pd.read_csv(out / "results.csv")
    assert len(df) == 2 and list(df.status) == ["ok", "ok"]
    assert list(df["sensors.torque_noise_std"]) == [0.0, 3.0]
    for c in ("interaction_torque_nm_per_kg.hip.stance.true",
              "estimator_error_nm_per_kg.knee.whole", "duration_s",
              "max_abs_motor_torque_nm", "seed"):
        assert c in df, c
    quiet, noisy = df.iloc[0], df.iloc[1]
    for j in ("hip", "knee"):
        for p in ("stance", "swing", "whole"):
            true = f"interaction_torque_nm_per_kg.{j}.{p}.true"
            assert quiet[true] == noisy[true], true
            err = f"estimator_error_nm_per_kg.{j}.{p}"
            assert noisy[err] > quiet[err], (err, quiet[err], noisy[err])
    assert quiet.max_abs_motor_torque_nm == 0.0  # no command at all
    assert (out / "fig_sensors.torque_noise_std.png").stat().st_size > 5000
    md = (out / "report.md").read_text()
    assert "2 trial(s): 2 finished (0 from an earlier run, 2 run now" in md
    metrics = out / "points" / "sensors.torque_noise_std=3" / "seed0" / "metrics.json"
    mtime = metrics.stat().st_mtime_ns
    # resume: the rerun runs nothing and rewrites the same table
    assert main(argv) == 0
    assert metrics.stat().st_mtime_ns == mtime
    assert "2 finished (2 from an earlier run, 0 run now" in (
        out / "report.md").read_text()
    again = pd.read_csv(out / "results.csv")
    pd.testing.assert_frame_equal(df, again)
    # an interrupted trial is not finished: it runs again
    m = json.loads(metrics.read_text())
    metrics.write_text(json.dumps({**m, "interrupted": True}))
    trials = plan_sweep(SweepConfig(grid=("sensors.torque_noise_std=0,3",),
                                    controller="none", duration=3.0), out)
    assert [t.finished for t in trials] == [True, False]
    # another definition into the same folder is refused
    assert main([*argv[:-3], "--duration", "4", "--no-progress"]) == 2


def test_linked_fields_take_each_value_together(tmp_path):
    cfg = SweepConfig(grid=("cuffs.thigh.stiffness+cuffs.shank.stiffness="
                            "2000,8000",), duration=2.0)
    trials = plan_sweep(cfg, tmp_path)
    assert [(t.scenario.cuffs.thigh.stiffness, t.scenario.cuffs.shank.stiffness)
            for t in trials] == [(2000.0, 2000.0), (8000.0, 8000.0)]
    assert trials[0].point == "cuffs.thigh.stiffness+cuffs.shank.stiffness=2000"
    with pytest.raises(SweepError, match="also swept"):
        plan_sweep(SweepConfig(grid=cfg.grid, overrides=(
            "cuffs.shank.stiffness=1000",)), tmp_path / "b")


@pytest.mark.parametrize("argv,names", [
    (["--protocol", "transparency", "--controller", "wecc"],
     ["--controller", "the protocol sets the conditions"]),
    (["--protocol", "transparency", "--grid", "drive=on,no-drive"],
     ["--grid drive", "the protocol sets it"]),
    (["--protocol", "transparency", "--grid",
      "controller.mode=transparent,haptic"],
     ["--grid controller.mode", "the protocol sets it"]),
    (["--protocol", "transparency", "--subjects", "4"], ["--subjects", "1..3"]),
])
def test_protocol_sweep_options_give_one_line(tmp_path, capsys, argv, names):
    base = ["sweep", "--out", str(tmp_path / "o"), "--no-progress",
            "--grid", "cuffs.thigh.stiffness=2000,8000"]
    assert main([*base, *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    for n in names:
        assert n in err, (n, err)


@pytest.mark.slow  # 6 closed-loop trials
def test_protocol_sweep_runs_the_paper_protocol_at_each_point(tmp_path):
    """Two cuff stiffnesses, the transparency protocol (no-drive,
    simplified, WECC, WECC closed chain) at each: a row per point and condition with Table
    VI's cells on the paper's basis and in truth. Physics: at both points
    WECC's basis hip stance is below no-drive's (measured on 5 s trials:
    0.12 vs 0.18 Nm/kg), as in the paper (0.08 vs 0.13)."""
    out = tmp_path / "ps"
    argv = ["sweep", "--out", str(out), "--protocol", "transparency",
            "--grid", "cuffs.thigh.stiffness+cuffs.shank.stiffness=2000,10000",
            "--duration", "5", "--jobs", "2", "--no-progress"]
    # (5 s: 4 s after the 1 s discard hold one complete gait cycle; 4 s
    # trials have none and give empty cells)
    assert main(argv) == 0
    df = pd.read_csv(out / "results.csv")
    assert len(df) == 8 and set(df.status) == {"ok"}
    assert list(df.condition[:4]) == ["no-drive", "simplified", "wecc",
                                      "wecc-closed-chain"]
    for _, g in df.groupby("cuffs.thigh.stiffness+cuffs.shank.stiffness"):
        c = g.set_index("condition")
        assert c.loc["wecc", "hip.stance.basis"] < c.loc["no-drive",
                                                         "hip.stance.basis"]
        assert c.loc["wecc", "hip.stance.paper"] == 0.08
        assert c["hip.stance.true"].notna().all()
    fig = out / "fig_cuffs.thigh.stiffness+cuffs.shank.stiffness.png"
    assert fig.stat().st_size > 10_000
    res = out / "points" / "cuffs.thigh.stiffness+cuffs.shank.stiffness=2000"
    assert (res / "results.json").is_file() and (res / "report.md").is_file()
    mtime = (res / "results.json").stat().st_mtime_ns
    assert main(argv) == 0            # resume: both points finished
    assert (res / "results.json").stat().st_mtime_ns == mtime
    pd.testing.assert_frame_equal(df, pd.read_csv(out / "results.csv"))


def test_protocol_points_build_their_params_on_the_scenarios_file(tmp_path):
    """A point's params.yaml is the scenario's own parameter file
    (``--set params_file=``) with the point's ``params.`` fields, in both
    kinds of sweep: the single-stance backpack mass 1.5 kg of the given
    file stays, the swept thigh mass is 0.5 kg."""
    base = tmp_path / "mine.yaml"
    base.write_text("virtual_mass_single: {backpack: 1.5}\n")
    grid = ("params.virtual_mass_single.thigh=0.5",)
    over = (f"params_file={base}",)
    for cfg, plan in (
            (SweepConfig(grid=grid, overrides=over, duration=2.0), plan_sweep),
            (SweepConfig(grid=grid, overrides=over, duration=20.0,
                         protocol="transparency"), plan_protocol_sweep)):
        out = tmp_path / ("protocol" if cfg.protocol else "trials")
        plan(cfg, out)
        p = load_params(out / "points" / "params.virtual_mass_single.thigh=0.5"
                        / "params.yaml")
        assert p.virtual_mass_single.backpack == 1.5, cfg.protocol
        assert p.virtual_mass_single.thigh == 0.5, cfg.protocol


def test_protocol_sweep_refuses_a_folder_of_another_sweep(tmp_path):
    cfg = SweepConfig(grid=("cuffs.thigh.stiffness=2000,8000",),
                      duration=20.0, protocol="transparency")
    (tmp_path / "sweep.json").write_text(json.dumps(
        {**cfg.definition(), "duration": 30.0}))
    with pytest.raises(SweepError, match="holds another sweep"):
        plan_protocol_sweep(cfg, tmp_path)
    assert len(plan_protocol_sweep(cfg, tmp_path, overwrite=True)) == 2
