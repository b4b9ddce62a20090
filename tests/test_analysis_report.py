"""Report pipeline on synthetic logs: files written, tables hold the numbers."""

import json
import pickle

import numpy as np
import pytest

from exo_drake.experiments.friction.identification import (FrictionResult,
                                                           JointFit)
from exo_drake.experiments.protocol.trial_analysis import (TrialMeta,
                                                           analyze_trial)
from exo_drake.experiments.protocol.report import write_report
from exo_drake.logs.synthetic import Levels, synthetic_log
from exo_drake.config.params import load_params

pytestmark = pytest.mark.slow  # closed-loop simulations: -m 'not slow' skips

MASS = {"s1": 60.0, "s2": 80.0}
# Hip stance level [Nm] per condition; subjects and trials add offsets.
BASE = {"no-drive": 10.0, "simplified": 12.0, "wecc": 6.0}
SUBJ = {"s1": 0.0, "s2": 1.5}
TRIAL = (0.0, 0.4)


def _level(c, s, k):
    return BASE[c] + SUBJ[s] + TRIAL[k]


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    analyses = []
    for exp, conds in (("transparency", ("no-drive", "simplified", "wecc")),
                       ("haptic", ("simplified", "wecc"))):
        for c in conds:
            for s in MASS:
                for k in range(len(TRIAL)):
                    st = _level(c, s, k)
                    lv = Levels(tau_true={"hip": (st, 4.0 + k), "knee": (5.0, 2.0)},
                                desired=({"hip": (2.0, 1.0), "knee": (1.0, 1.0)}
                                         if exp == "haptic" else
                                         {"hip": (0.0, 0.0), "knee": (0.0, 0.0)}),
                                human={"hip": (20.0 * (1.2 if c == "wecc" else 1.0), 8.0),
                                       "knee": (10.0, 5.0)})
                    log, _ = synthetic_log(duration=14.0, levels=lv, seed=k)
                    if exp == "transparency" and c == "wecc":
                        log["tau_int_estimate_gamma0"] = 0.9 * log["tau_int_estimate"]
                    # Felt = half the truth; the person's net force on the
                    # exo (3, -6) N per 10 kg of body mass.
                    felt = 0.5 * log["tau_int_true"]
                    log["tau_int_joint_true"] = felt
                    log["tau_int_fly_true"] = np.c_[
                        np.full(len(felt), 0.3 * MASS[s]),
                        np.full(len(felt), -0.6 * MASS[s]), felt]
                    a = analyze_trial(log, TrialMeta(exp, c, s, k, MASS[s]))
                    analyses.append(pickle.loads(pickle.dumps(a)))  # picklable
    fr = FrictionResult({"left_hip": JointFit("left_hip", 4.9, 4.7, 0.99, 4000)},
                        True, 10.0)
    res = write_report(out, analyses, friction=fr, friction_truth=load_params())
    return out, res, analyses


def test_files_written(report):
    out, res, _ = report
    for name in ("report.md", "results.json", "fig5_transparency.png",
                 "fig6_human_effort.png", "fig7_desired_torque.png",
                 "fig8_haptic.png", "fig9_hip_power.png", "fig10_gamma.png",
                 "fig12_joint_positions.png"):
        p = out / name
        assert p.is_file() and p.stat().st_size > 1000, name
        if name.endswith(".png"):
            assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert set(res["files"].values()) >= {"fig5_transparency.png", "fig10_gamma.png"}
    json.loads((out / "results.json").read_text())  # strict JSON


def test_transparency_table_numbers(report):
    out, res, analyses = report
    # Equal cycle counts per trial make the pooled mean a plain average.
    n_cyc = {a.meta.subject: a.n_cycles for a in analyses}
    assert len(set(n_cyc.values())) == 1  # every trial has the same cycles
    block = res["transparency"]["interaction_torque_nm_per_kg"]["hip/stance"]
    md = (out / "report.md").read_text()
    for c in BASE:
        # Pooled mean over equal-sized trials of level / body mass.
        expect = np.mean([_level(c, s, k) / MASS[s] for s in MASS
                          for k in range(len(TRIAL))])
        assert block["mean"][c] == pytest.approx(expect, rel=1e-9)
        assert f"{expect:.3f} (" in md
    # WECC 6 Nm < no-drive 10 < simplified 12 (Nm/kg ordering holds too).
    assert block["ordering"] == "c3 < c1 < c2"
    assert block["p_condition"] < 1e-3
    row = next(l for l in md.splitlines() if l.startswith("| Hip/Stance"))
    assert "c3 < c1 < c2 | c3 < c1 < c2" in row  # ours | paper
    assert "0.13 (0.03)" in row  # paper's no-drive value alongside


def test_felt_table_and_windows(report):
    """The felt table (Table VI-shaped, with HSD) holds half the truth; the
    window block holds, per condition, the person's net force 0.3 / 0.6
    N/kg in every window and in each window a felt torque half the true
    one; report.md shows both."""
    out, res, analyses = report
    r = res["transparency"]
    felt = r["felt_interaction_torque_nm_per_kg"]["hip/stance"]
    true = r["interaction_torque_nm_per_kg"]["hip/stance"]
    for c in BASE:
        assert felt["mean"][c] == pytest.approx(0.5 * true["mean"][c],
                                                rel=1e-9)
    assert felt["ordering"]
    w = r["windows"]
    for c in BASE:
        for win in ("initial_double_stance", "single_stance",
                    "terminal_double_stance", "swing"):
            f = w["person_net_force_n_per_kg"][c][win]
            assert f["horizontal"] == pytest.approx(0.3)
            assert f["vertical"] == pytest.approx(0.6)
            x = w["interaction_torque_nm_per_kg"][c]["hip"][win]
            assert x["felt"] == pytest.approx(0.5 * x["true"], rel=1e-9)
    assert "haptic" in res and "windows" in res["haptic"]
    md = (out / "report.md").read_text()
    assert "Felt -- the moment of the person's wrenches" in md
    assert "| terminal double stance | net force |" in md


def test_haptic_table_numbers(report):
    out, res, _ = report
    block = res["haptic"]["tracking_error_nm_per_kg"]["hip/stance"]
    for c in ("simplified", "wecc"):
        # |true - desired| = true + desired (opposite signs): level + 2 Nm.
        expect = np.mean([(_level(c, s, k) + 2.0) / MASS[s] for s in MASS
                          for k in range(len(TRIAL))])
        assert block["mean"][c] == pytest.approx(expect, rel=1e-9)
    md = (out / "report.md").read_text()
    assert "## Haptic rendering (Table VIII)" in md
    row = next(l for l in md.splitlines()
               if l.startswith("| Hip/Swing") and "0.49" in l)
    assert "0.04 (0.01)" in row


def test_human_effort_normalised_to_no_drive(report):
    _, res, _ = report
    eff = res["transparency"]["human_effort"]
    assert eff["unit"] == "no-drive = 1"
    hip = eff["joints"]["hip"]
    # No-drive is 1 by construction; WECC's stance effort is 1.2x, i.e.
    # whole-cycle (0.6 * 24 + 0.4 * 8) / (0.6 * 20 + 0.4 * 8) = 17.6/15.2.
    assert hip["mean"]["no-drive"] == pytest.approx(1.0)
    assert hip["mean"]["wecc"] == pytest.approx(17.6 / 15.2)
    assert hip["mean"]["simplified"] == pytest.approx(1.0)


def test_friction_table(report):
    out, res, _ = report
    f = res["friction"]["joints"]["left_hip"]
    assert f["c0_true"] == 5.01 and f["c1_true"] == 4.58
    assert f["c0_rel_error"] == pytest.approx(4.9 / 5.01 - 1)
    md = (out / "report.md").read_text()
    assert "| Left hip | 4.90 | 5.01 | 5.01 | 4.70 | 4.58 | 4.58 | 0.990 | 0.96 |" in md


def test_bad_meta():
    with pytest.raises(ValueError, match="condition"):
        TrialMeta("haptic", "no-drive", "s1", 0, 70.0)
    with pytest.raises(ValueError, match="body_mass"):
        TrialMeta("transparency", "wecc", "s1", 0, -1.0)


def _one_trial_each(tmp_path, *, n_subjects, noise):
    analyses = []
    for c in BASE:
        for s in list(MASS)[:n_subjects]:
            lv = Levels(tau_true={"hip": (BASE[c], 4.0), "knee": (5.0, 2.0)},
                        desired={"hip": (0.0, 0.0), "knee": (0.0, 0.0)},
                        human={"hip": (20.0, 8.0), "knee": (10.0, 5.0)})
            log, _ = synthetic_log(duration=14.0, levels=lv, seed=0)
            analyses.append(analyze_trial(log, TrialMeta(
                "transparency", c, s, 1, MASS[s], noise=noise)))
    return analyses


def test_one_trial_report_has_tables_and_says_why_no_test(tmp_path):
    # `--subjects 1 --trials 1`: the ANOVA has no residual degrees of
    # freedom; the report is still written, with the descriptive tables
    analyses = _one_trial_each(tmp_path, n_subjects=1, noise={})
    res = write_report(tmp_path, analyses)
    block = res["transparency"]["interaction_torque_nm_per_kg"]["hip/stance"]
    assert block["p_condition"] is None and block["ordering"] == ""
    assert "no residual degrees of freedom" in block["test_note"]
    assert block["mean"]["wecc"] == pytest.approx(6.0 / 60.0, rel=1e-9)
    md = (tmp_path / "report.md").read_text()
    row = next(l for l in md.splitlines() if l.startswith("| Hip/Stance"))
    assert "0.100 (" in row and "| – | <0.001 |" in row  # ours – | paper
    assert "no test: 3 data points for 3 conditions" in md
    # no noise: the report says the trials are identical
    assert "trials of one condition and subject are identical" in md
    assert (tmp_path / "fig5_transparency.png").is_file()


def test_report_states_trial_noise_and_unit(tmp_path):
    analyses = _one_trial_each(tmp_path, n_subjects=2,
                               noise={"torque_noise_std": 0.1})
    res = write_report(tmp_path / "t", analyses)
    md = (tmp_path / "t" / "report.md").read_text()
    assert "Trials differ only by their sensor noise" in md
    assert "torque_noise_std = 0.1" in md and "per-trial means" in md
    assert res["statistics"]["unit"] == "trial"
    # two subjects, one trial each: the additive model has 2 residual dof
    block = res["transparency"]["interaction_torque_nm_per_kg"]["hip/stance"]
    assert block["formula"] == "y ~ C(cond) + C(subj)"
    res = write_report(tmp_path / "c", analyses, statistics="cycle")
    md = (tmp_path / "c" / "report.md").read_text()
    assert "pseudo-replication" in md and res["statistics"]["unit"] == "cycle"
