"""What a user of `exo-drake` meets: help on every flag, the progress bar
only on a terminal, fault ticks named by bit, no third-party warning on a
default run, the friction-only report's command, the friction CSV columns
in `experiment friction --help`."""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import exo_drake.cli.main as cli
from exo_drake.cli import flags as cli_flags
from exo_drake.experiments.friction.csv_log import CSV_COLUMNS_DOC
from exo_drake.runs.warning_log import captured_warnings
from exo_drake.cli import arguments, experiment as experiment_cmd
from exo_drake.logs.summary import format_table
from exo_drake.ports import Fault, bit_counts, format_fault_counts


def _subparsers(parser: argparse.ArgumentParser):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            yield from action.choices.items()


def test_every_flag_of_every_subcommand_has_help():
    parser = cli.build_parser()
    subs = dict(_subparsers(parser))
    assert set(subs) == set(cli.SUBCOMMANDS)  # every module imported
    missing = []
    for name, sub in subs.items():
        for action in sub._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            if not (action.help or "").strip():
                missing.append(f"{name} {'/'.join(action.option_strings) or action.dest}")
    assert missing == []


class _TTY:
    def __init__(self, tty: bool):
        self.tty = tty

    def isatty(self):
        return self.tty

    def write(self, s):  # pragma: no cover - nothing is printed
        return len(s)


@pytest.mark.parametrize("flags, tty, expected", [
    ([], True, True),                  # a terminal: on by default
    ([], False, False),                # a pipe or file: off
    (["--progress"], False, True),     # forced on
    (["--quiet"], True, False),        # turned off on a terminal
])
def test_progress_on_a_terminal_unless_quiet(monkeypatch, flags, tty, expected):
    p = argparse.ArgumentParser()
    cli_flags.add_progress_flags(p)
    args = p.parse_args(flags)
    monkeypatch.setattr(sys, "stdout", _TTY(tty))
    monkeypatch.setattr(sys, "stderr", _TTY(tty))
    assert cli_flags.progress_wanted(args) is expected


@pytest.mark.parametrize("command", ["simulate", "experiment", "sweep",
                                     "tune"])
def test_one_flag_turns_the_progress_bar_off(capsys, command):
    # -q, --quiet and the older --no-progress are one option, listed once
    with pytest.raises(SystemExit):
        cli.main([command, "--help"])
    out = capsys.readouterr().out
    assert out.count("--no-progress") == 1 and "-q, --quiet, --no-progress" in out
    p = argparse.ArgumentParser()
    cli_flags.add_progress_flags(p)
    assert p.parse_args(["--no-progress"]).quiet is True


def test_progress_and_quiet_exclude_each_other(capsys):
    with pytest.raises(SystemExit):
        cli.main(["simulate", "--progress", "--quiet"])
    assert "not allowed with argument" in capsys.readouterr().err


def test_fault_ticks_counted_per_bit():
    f = np.array([0, Fault.QP_FAILED, Fault.QP_FAILED | Fault.COMMAND_CLIPPED,
                  Fault.COMMAND_CLIPPED, 0], dtype=float)
    counts = bit_counts(f, zeros=True)
    assert list(counts) == [b.name for b in Fault if b]  # every bit, in bit order
    assert counts["QP_FAILED"] == 2 and counts["COMMAND_CLIPPED"] == 2
    assert sum(counts.values()) == 4  # the tick with both bits counts twice
    assert format_fault_counts(counts) == "QP_FAILED 2, COMMAND_CLIPPED 2"
    assert format_fault_counts(bit_counts([0, 0])) == "none"


def test_summary_names_the_fault_bits():
    joint = {ph: {"true": 0.1, "estimated": 0.1} for ph in ("stance", "swing", "whole")}
    err = {ph: 0.0 for ph in ("stance", "swing", "whole")}
    m = {"controller": "wecc", "mode": "transparent", "drive": "on",
         "subject": "mean", "duration_s": 10.0, "realtime_factor": 0.5,
         "interaction_torque_nm_per_kg": {"hip": joint, "knee": joint},
         "estimator_error_nm_per_kg": {"hip": err, "knee": err},
         "max_abs_motor_torque_nm": 80.0, "saturated_ticks": 3, "faults": 14,
         "fault_ticks_by_bit": {**{b.name: 0 for b in Fault if b},
                                "QP_FAILED": 6, "COMMAND_CLIPPED": 8}}
    assert "fault ticks 14 (QP_FAILED 6, COMMAND_CLIPPED 8)" in format_table(m)
    m.update(faults=0, fault_ticks_by_bit={b.name: 0 for b in Fault if b})
    assert format_table(m).split("\n")[-2].endswith("fault ticks 0")


@pytest.mark.slow  # a subprocess simulation
def test_short_simulate_through_the_entry_point_prints_no_warning(tmp_path):
    """The CLI in a subprocess, stderr a pipe: no warning line (Drake's
    note on the ground half space and deformable contact was one), no
    progress bar (not a terminal); metrics.json names the fault bits."""
    out = tmp_path / "run"
    r = subprocess.run(
        [sys.executable, "-m", "exo_drake.cli.main", "simulate", "--duration",
         "0.3", "--out", str(out)], capture_output=True, text=True,
        timeout=600, env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})
    assert r.returncode == 0, r.stderr
    assert [ln for ln in r.stderr.splitlines() if "warning" in ln.lower()] == []
    assert "sim s" not in r.stderr and "%|" not in r.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert set(m["fault_ticks_by_bit"]) == {b.name for b in Fault if b}
    assert m["faults"] == 0 and sum(m["fault_ticks_by_bit"].values()) == 0


def _experiment_args(*argv: str) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    arguments.experiment(p)
    return p.parse_args(list(argv))


def test_friction_only_command_has_no_trial_flags():
    cmd = experiment_cmd.command_line(_experiment_args(
        "friction", "--out", "fr", "--friction-period", "20"))
    assert cmd == ["experiment", "friction", "--out", "fr",
                   "--friction-period", "20"]
    walk = experiment_cmd.command_line(_experiment_args(
        "transparency", "friction", "--out", "x", "--trials", "2"))
    assert walk[5:13] == ["--subjects", "3", "--trials", "2", "--duration",
                          "65", "--seed", "0"]


def test_friction_help_lists_the_csv_columns(capsys):
    with pytest.raises(SystemExit):
        cli.main(["experiment", "--help"])
    text = capsys.readouterr().out
    for column in ("tau_motor_LH", "q_LH, q_LK, q_RH, q_RK", "theta0",
                   "segment"):
        assert column in text


def test_captured_warnings_go_to_the_log_with_a_count(tmp_path):
    path = tmp_path / "warnings.log"
    path.write_text("an earlier run's\n")
    with captured_warnings(path) as log:
        for _ in range(3):
            warnings.warn("small sample", UserWarning)
        warnings.warn("old API", FutureWarning)
    assert log.total == 4
    text = path.read_text()
    assert text.startswith("4 warning(s) by source and category:")
    assert text.count("UserWarning: small sample") == 3
    assert "earlier" not in text
    assert log.summary().startswith("4 warning(s) (test_cli_surface "
                                    "UserWarning 3, test_cli_surface "
                                    "FutureWarning 1)")
    with captured_warnings(path) as log:
        pass
    assert log.total == 0 and not path.exists() and log.summary() == ""


def test_readme_lists_the_friction_csv_columns_as_the_code_reads_them():
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    assert CSV_COLUMNS_DOC in readme
