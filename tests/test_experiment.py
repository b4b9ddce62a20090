"""The experiment runner (`exo-drake experiment`): a tiny transparency run end
to end, flag validation, a crashing trial, the friction protocol, and the
issue's ordering test (Table VI stance ordering, swing parity)."""

import dataclasses as dc
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from exo_drake.experiments.protocol.options import (CLOSED_CHAIN_OVERRIDES,
                                                    PROTOCOL_CONDITIONS,
                                                    PAPER_CONDITIONS,
                                                    PROTOCOLS,
                                                    ExperimentConfig,
                                                    ExperimentError)
from exo_drake.experiments.protocol.trial_analysis import scenario_meta
from exo_drake.logs.paper_values import CLOSED_CHAIN
from exo_drake.experiments.protocol.experiment import (FrictionSpec,
                                                       plan_friction,
                                                       plan_trials,
                                                       run_planned, trial_seed)
from exo_drake.runs.workers import cap_jobs
from exo_drake.cli.main import build_parser, main
from exo_drake.config.params import JOINT_NAMES, load_params
from exo_drake.config.scenario import load_scenario

pytestmark = pytest.mark.slow  # closed-loop simulations: -m 'not slow' skips

# One subject, one 8 s trial per condition: with the 1 s start discarded
# (trials < 10 s) that is 3 complete gait cycles per condition (left heel
# strikes at ~2.9 and ~5.9 s, right at ~1.4, ~4.4 and ~7.4 s at the 1.5 s
# metronome step).
TINY = ["experiment", "transparency", "--subjects", "1", "--trials", "1",
        "--duration", "8", "--jobs", "2", "--no-progress", "--record"]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("tiny")
    code = main([*TINY, "--out", str(out)])
    return out, code, json.loads((out / "results.json").read_text())


def test_tiny_transparency_run_writes_report(tiny, capsys):
    out, code, res = tiny
    assert code == 0
    # Four conditions (the paper's three and c4) x one subject x one
    # trial, all finished.
    assert res["run"]["n_tasks"] == 4 and res["run"]["n_ok"] == 4
    assert res["failed"] == []
    assert [t["condition"] for t in res["tasks"]] == [
        "no-drive", "simplified", "wecc", CLOSED_CHAIN]
    for t in res["tasks"]:
        assert t["status"] == "ok" and t["n_cycles"] >= 2, t
        d = Path(t["out_dir"])
        assert d == out / "trials" / "transparency" / t["condition"] / "mean" / "trial1"
        for f in ("scenario.yaml", "log.npz", "metrics.json"):
            assert (d / f).is_file(), (d, f)
        # --record: the first WECC trial's Meshcat replay, no other
        replay = d / "replay.html"
        assert replay.is_file() == (t["condition"] == "wecc"), t["condition"]
        if replay.is_file():
            assert replay.stat().st_size > 100_000
        assert t["discard_s"] == 1.0  # 8 s < 10 s: the short-trial discard
    # The protocol reached the scenario of each run folder.
    trials = out / "trials" / "transparency"
    nd = load_scenario(trials / "no-drive/mean/trial1/scenario.yaml")
    assert (nd.controller_name, nd.drive) == ("none", "no-drive")
    wc = load_scenario(trials / "wecc/mean/trial1/scenario.yaml")
    assert (wc.controller_name, wc.controller.mode) == ("wecc", "transparent")
    # Per-trial seeds: derived, distinct, recorded.
    seeds = [t["seed"] for t in res["tasks"]]
    assert len(set(seeds)) == 4
    cc = load_scenario(trials / CLOSED_CHAIN / "mean/trial1/scenario.yaml")
    assert cc.controller.double_stance == "closed_chain"
    assert seeds[2] == trial_seed(0, "transparency", "wecc", "mean", 1)
    md = (out / "report.md").read_text()
    assert "## Transparency (Table VI)" in md and "## Runs" in md
    assert "exo-drake experiment transparency --out" in md  # how to reproduce
    for fig in ("fig5_transparency.png", "fig6_human_effort.png",
                "fig9_hip_power.png", "fig10_gamma.png",
                "fig12_joint_positions.png"):
        p = out / fig
        assert p.is_file() and p.stat().st_size > 5000, fig
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert set(res["transparency"]["conditions"]) == {
        "no-drive", "simplified", "wecc", CLOSED_CHAIN}
    # one subject, one trial a condition: no test is possible, the report
    # says so instead of dying in the ANOVA; the trials differ by their
    # seeded 0.1 Nm gauge noise, and the report says that too
    block = res["transparency"]["interaction_torque_nm_per_kg"]["hip/stance"]
    assert block["p_condition"] is None
    assert "no residual degrees of freedom" in block["test_note"]
    assert "Trials differ only by their sensor noise" in md
    assert "torque_noise_std = 0.1" in md
    assert res["statistics"]["unit"] == "trial"
    assert wc.sensors.torque_noise_std == 0.1


def _numbers(res: dict) -> dict:
    """results.json without what changes from run to run (wall times,
    real-time factors, the command line)."""
    rows = [{k: v for k, v in t.items()
             if k not in ("wall_time_s", "realtime_factor", "out_dir")}
            for t in res["tasks"]]
    return {"transparency": res["transparency"], "tasks": rows,
            "failed": res["failed"]}


def test_a_killed_experiment_resumes_to_the_same_report(tiny, tmp_path,
                                                        capsys):
    # The run folder of an experiment killed while its WECC trial ran (as
    # run_folder.py leaves one: scenario.yaml, the last checkpoint of the
    # log, a temporary file, no metrics, no complete.json; no report yet).
    # The same command again runs only that trial and reports the numbers
    # of the uninterrupted run.
    out, _, res = tiny
    shutil.copytree(out, tmp_path / "killed")
    killed = tmp_path / "killed"
    wecc = killed / "trials/transparency/wecc/mean/trial1"
    for f in ("complete.json", "metrics.json", "report.md", "results.json"):
        for d in (wecc, killed):
            (d / f).unlink(missing_ok=True)
    (wecc / ".metrics.json.partial").write_text("{")
    nodrive = killed / "trials/transparency/no-drive/mean/trial1/log.npz"
    mtime = nodrive.stat().st_mtime_ns
    capsys.readouterr()
    assert main([*TINY, "--out", str(killed)]) == 0
    err = capsys.readouterr().err
    # four conditions (the closed-chain WECC the fourth), one unfinished
    assert ("3 trial(s) complete there are analysed from their run folders, "
            "1 unfinished one(s) run again") in err
    assert nodrive.stat().st_mtime_ns == mtime          # not run again
    assert (wecc / "complete.json").is_file()            # run again, whole
    assert not (wecc / ".metrics.json.partial").exists()
    again = json.loads((killed / "results.json").read_text())
    assert _numbers(again) == _numbers(res)
    # and a third time: everything complete, nothing runs, same numbers
    assert main([*TINY, "--out", str(killed)]) == 0
    assert "4 trial(s) complete" in capsys.readouterr().err
    assert _numbers(json.loads((killed / "results.json").read_text())) == \
        _numbers(res)


def test_other_flags_into_the_same_out_are_refused(tiny, capsys):
    out, _, res = tiny
    log = out / "trials/transparency/wecc/mean/trial1/log.npz"
    mtime = log.stat().st_mtime_ns
    argv = [*TINY, "--out", str(out)]
    argv[argv.index("--duration") + 1] = "7"
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "4 trial folder(s) hold a run of another scenario" in err
    assert "--overwrite" in err
    assert log.stat().st_mtime_ns == mtime


def test_report_only_rebuilds_from_run_folders(tiny):
    """--report-only simulates nothing and gives the same numbers."""
    out, _, res = tiny
    log = out / "trials/transparency/wecc/mean/trial1/log.npz"
    mtime = log.stat().st_mtime_ns
    assert main([*TINY, "--out", str(out), "--report-only"]) == 0
    assert log.stat().st_mtime_ns == mtime  # the trial was not re-run
    again = json.loads((out / "results.json").read_text())
    a = again["transparency"]["interaction_torque_nm_per_kg"]["knee/stance"]["mean"]
    b = res["transparency"]["interaction_torque_nm_per_kg"]["knee/stance"]["mean"]
    assert a == pytest.approx(b, rel=1e-12)
    assert "--report-only" in again["run"]["command"]
    assert again["run"]["command"].startswith(res["run"]["command"])


def _transparency_means(tiny, block="interaction_torque_nm_per_kg"):
    _, _, res = tiny
    return {k: v["mean"] for k, v in res["transparency"][block].items()}


def test_transparency_stance_ordering_as_the_paper(tiny):
    """Table VI is the whole-body estimate for every condition (Appendix A);
    on that basis, as the paper: in stance WECC < simplified at hip and
    knee (paper 0.08 vs 0.16, 0.07 vs 0.14 Nm/kg) and WECC < no-drive at
    the hip (0.08 vs 0.13). Measured in this 8 s run: hip 0.128 vs 0.185 /
    0.167, knee 0.095 vs 0.161 / 0.108 (simplified / no-drive)."""
    m = _transparency_means(tiny, "paper_basis_interaction_torque_nm_per_kg")
    failures = []  # every check, so one run shows all the numbers
    for j in ("hip", "knee"):
        st = m[f"{j}/stance"]
        if not st["wecc"] < st["simplified"]:
            failures.append(f"{j} stance WECC {st['wecc']:.3f} !< simplified "
                            f"{st['simplified']:.3f}")
    st = m["hip/stance"]
    if not st["wecc"] < st["no-drive"]:
        failures.append(f"hip stance WECC {st['wecc']:.3f} !< no-drive "
                        f"{st['no-drive']:.3f}")
    assert not failures, "; ".join(failures)


def test_transparency_swing_parity_as_the_paper(tiny):
    """Issue 5: in swing WECC and simplified within 0.02 Nm/kg (Table VI:
    hip 0.07 vs 0.06, knee 0.07 vs 0.07), on the ground truth. Measured in
    this 8 s run: hip 0.086 vs 0.074, knee 0.082 vs 0.081."""
    m = _transparency_means(tiny)
    for j in ("hip", "knee"):
        sw = m[f"{j}/swing"]
        assert abs(sw["wecc"] - sw["simplified"]) <= 0.02, (j, sw)


@pytest.mark.parametrize("flags, names", [
    (["--subjects", "0"], ["--subjects", "1..3"]),
    (["--subjects", "4"], ["--subjects", "1..3"]),
    (["--trials", "0"], ["--trials", ">= 1"]),
    (["--duration", "0"], ["--duration", "(0, 3600]"]),
    (["--duration", "-3"], ["--duration", "discarded"]),
    (["--jobs", "0"], ["--jobs", ">= 1"]),
    (["--seed", "-1"], ["--seed", "2^32"]),
    (["--discard", "9", "--duration", "8"], ["--discard", "[0, duration=8)"]),
    (["--friction-amplitudes", "5,100"], ["--friction-amplitudes", "(0, 80]"]),
    (["--set", "speed_kmh=99"], ["speed_kmh", "(0, 4]"]),
    (["--conditions", "wecc,c3"],
     ["--conditions", "no-drive,simplified,wecc,wecc-closed-chain",
      "got wecc,c3"]),
    (["--conditions", ","], ["--conditions", "got nothing"]),
])
def test_bad_flags_name_the_flag_and_range(tmp_path, capsys, flags, names):
    code = main(["experiment", "transparency", "--out", str(tmp_path), *flags])
    assert code == 2
    err = capsys.readouterr().err
    for n in names:
        assert n in err, (n, err)
    assert not (tmp_path / "report.md").exists()  # nothing ran


def test_argparse_rejects_non_numbers(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        main(["experiment", "haptic", "--out", str(tmp_path), "--trials", "two"])
    assert e.value.code == 2
    assert "--trials" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["experiment", "walking", "--out", str(tmp_path)])
    assert "'transparency'" in capsys.readouterr().err


def test_plan_protocols_and_short_trial_note(tmp_path):
    cfg = ExperimentConfig(experiments=("transparency", "haptic"), subjects=2,
                           trials=2, duration=20.0, jobs=1)
    specs = plan_trials(cfg, tmp_path)
    # (4 + 3 conditions) x 2 subjects x 2 trials, trial-major order.
    assert len(specs) == 28
    assert [s.trial for s in specs[:14]] == [1] * 14
    assert {s.subject for s in specs} == {"mean", "light"}
    hap = [s for s in specs if s.experiment == "haptic"]
    assert {s.scenario.controller.mode for s in hap} == {"haptic"}
    assert {s.scenario.controller_name for s in hap} == {"simplified", "wecc"}
    nd = [s for s in specs if s.condition == "no-drive"]
    assert {(s.scenario.controller_name, s.scenario.drive) for s in nd} == {("none", "no-drive")}
    assert all(s.discard_s == 5.0 and s.scenario.duration == 20.0 for s in specs)
    light = next(s for s in specs if s.subject == "light")
    assert light.scenario.subject.body_mass == 58.7  # models/subjects.yaml
    assert len({s.scenario.seed for s in specs}) == 28
    assert set(PROTOCOLS) == {"transparency", "haptic"}
    short = ExperimentConfig(duration=6.0)
    assert short.validate().discard_for(6.0) == 1.0
    assert any("only the first 1 s" in n for n in short.notes())
    assert not ExperimentConfig(duration=65.0).notes()
    with pytest.raises(ExperimentError, match="--subjects"):
        ExperimentConfig(subjects=2.5).validate()
    with pytest.raises(ExperimentError, match="--noise"):
        ExperimentConfig(noise=-1.0).validate()
    noiseless = ExperimentConfig(noise=0.0)
    assert any("--noise 0" in n for n in noiseless.notes())
    assert all(s.scenario.sensors.torque_noise_std == 0.0
               for s in plan_trials(noiseless, tmp_path))
    assert {s.scenario.sensors.torque_noise_std for s in specs} == {0.1}
    # an explicit override wins over --noise
    over = ExperimentConfig(overrides=("sensors.torque_noise_std=0.3",))
    assert plan_trials(over, tmp_path)[0].scenario.sensors.torque_noise_std \
        == 0.3
    # "friction" alone plans no walking trial, one chirp per leg x amplitude.
    fr = ExperimentConfig(experiments=("friction",))
    assert plan_trials(fr, tmp_path) == []
    assert len(plan_friction(fr)) == 8


def test_conditions_select_the_papers_protocol_alone(tmp_path, capsys):
    """``--conditions`` (default: every condition of PROTOCOLS) keeps the
    named ones in every walking experiment: the paper's three give its five
    conditions (per subject and trial 5 of the 7 of ``all``: 45 of 63 with
    the default 3 subjects x 3 trials); a name no chosen experiment has is
    refused with the experiment's own."""
    one = dict(experiments=("transparency", "haptic"), subjects=1, trials=1)
    everything = plan_trials(ExperimentConfig(**one).validate(), tmp_path)
    assert len(everything) == 7
    paper = ExperimentConfig(**one, conditions=("wecc", "simplified",
                                                "no-drive")).validate()
    assert paper.conditions == PAPER_CONDITIONS   # PROTOCOLS' order
    specs = plan_trials(paper, tmp_path)
    assert len(specs) == 5
    assert {(s.experiment, s.condition) for s in specs} == {
        ("transparency", "no-drive"), ("transparency", "simplified"),
        ("transparency", "wecc"), ("haptic", "simplified"),
        ("haptic", "wecc")}
    # the same trials, seeds and folders as in the full plan
    assert [(s.key, s.scenario.seed, s.out_dir) for s in specs] == [
        (s.key, s.scenario.seed, s.out_dir) for s in everything
        if s.condition != CLOSED_CHAIN]
    only = ExperimentConfig(experiments=("haptic",), conditions=("wecc",),
                            subjects=1, trials=1).validate()
    assert [s.key for s in plan_trials(only, tmp_path)] == [
        "haptic/wecc/mean/trial1"]
    code = main(["experiment", "haptic", "--out", str(tmp_path / "x"),
                 "--conditions", "no-drive"])
    assert code == 2
    assert ("--conditions: no-drive is not a condition of haptic (theirs: "
            "simplified,wecc,wecc-closed-chain)") in capsys.readouterr().err
    # the flag's help names every condition there is
    sub = build_parser()._subparsers._group_actions[0].choices["experiment"]
    text = " ".join(sub.format_help().split())
    assert "of " + ", ".join(PROTOCOL_CONDITIONS) + " (default" in text


def test_fourth_condition_is_the_closed_chain_scenario():
    """c4 of both protocols is models/scenarios/wecc_closed_chain.yaml:
    the file equals the defaults + CLOSED_CHAIN_OVERRIDES field for field
    (the three options, β = 0.8, the load cells), c4's transparency trial
    equals the file (the default WECC's overrides are no-ops), c4's haptic
    one differs from it only in the mode; the analysis calls both
    "wecc-closed-chain", the default WECC "wecc"."""
    path = Path(__file__).resolve().parents[1] / "models" / "scenarios"
    yaml_cc = load_scenario(path / "wecc_closed_chain.yaml")
    assert yaml_cc == load_scenario(None, CLOSED_CHAIN_OVERRIDES)
    assert yaml_cc != load_scenario(None)
    assert yaml_cc.controller.double_stance == "closed_chain"
    assert yaml_cc.controller.estimator.inertia_gain == 0.8
    assert yaml_cc.sensors.load_cells.enabled
    tr = load_scenario(None, PROTOCOLS["transparency"][CLOSED_CHAIN])
    assert tr == yaml_cc
    hap = load_scenario(None, PROTOCOLS["haptic"][CLOSED_CHAIN])
    assert hap.controller.mode == "haptic"
    assert dc.replace(hap, controller=dc.replace(
        hap.controller, mode="transparent")) == yaml_cc
    assert scenario_meta(tr).condition == CLOSED_CHAIN
    assert scenario_meta(hap).experiment == "haptic"
    assert scenario_meta(hap).condition == CLOSED_CHAIN
    assert scenario_meta(load_scenario(None)).condition == "wecc"


def test_crashed_trial_is_reported_and_friction_is_identified(tmp_path):
    """A trial whose parameters are bad at run time (inside the worker) is
    listed with its error, not dropped; the friction chirps next to it
    still give Table III (rig: c0 within 10 %, c1 within 10 %, R² > 0.9,
    the issue's criterion for the identification)."""
    bad = tmp_path / "bad_params.yaml"
    bad.write_text("control_period: -1.0\n")
    cfg = ExperimentConfig(subjects=1, trials=1, duration=2.0)
    spec = plan_trials(cfg, tmp_path / "out")[2]  # the WECC trial
    spec = dc.replace(spec, scenario=dc.replace(spec.scenario,
                                                params_file=str(bad)))
    chirps = [FrictionSpec(leg, 0, 12.5, 8.0) for leg in ("left", "right")]
    r = run_planned(tmp_path / "out", [spec], chirps, jobs=2)
    o = r.outcomes[spec.key]
    assert o.status == "error" and "ParamError" in o.error
    assert "control_period" in o.error and o.traceback
    res = json.loads((tmp_path / "out" / "results.json").read_text())
    assert res["run"]["n_failed"] == 1
    assert res["failed"][0]["task"] == "transparency/wecc/mean/trial1"
    assert "control_period" in res["failed"][0]["traceback"]
    md = (tmp_path / "out" / "report.md").read_text()
    assert "FAILED" in md and "transparency/wecc/mean/trial1" in md
    assert "## Friction identification (Table III)" in md
    p = load_params()
    joints = res["friction"]["joints"]
    assert set(joints) == set(JOINT_NAMES)
    for name, f in joints.items():
        k = JOINT_NAMES.index(name)
        assert abs(f["c0"] / p.drive.coulomb[k] - 1) < 0.10, (name, f)
        assert abs(f["c1"] / p.drive.viscous[k] - 1) < 0.10, (name, f)
        assert f["r2"] > 0.9 and f["c0_true"] == pytest.approx(p.drive.coulomb[k])
    for leg in ("left", "right"):
        assert (tmp_path / "out" / "trials" / "friction" / f"chirp_{leg}.csv").is_file()
    assert not r.interrupted and np.isfinite(res["run"]["wall_time_s"])


def test_jobs_capped_by_cores_and_memory():
    # the issue: --jobs 100 started 27 workers using 10.4 GB on 2 cores
    n, why = cap_jobs(100, cores=2, memory_gb=10.4)
    assert n == 2 and "--jobs 100 capped to 2 (2 core(s))" in why
    n, why = cap_jobs(8, cores=16, memory_gb=2.2)   # 0.5 GB a worker
    assert n == 4 and "2.2 GB available" in why
    assert cap_jobs(None, cores=2, memory_gb=20.0) == (2, "")
    assert cap_jobs(1, cores=2, memory_gb=None) == (1, "")
    assert cap_jobs(3, cores=2, memory_gb=0.1)[0] == 1   # at least one
