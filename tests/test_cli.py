"""The `exo-drake` command line: dispatch, clear errors for bad flags, help
without Drake, and the one rule for a scenario field given twice."""

import argparse
import subprocess
import sys

import pytest

from exo_drake.cli import resolve, sweep as sweep_cmd
from exo_drake.cli.main import build_parser, main


def test_dynamics_prints_standing_gravity(capsys):
    assert main(["dynamics"]) == 0
    out = capsys.readouterr().out
    # Standing on the left leg: backpack row -7.938 Nm (tests/test_dynamics.py).
    assert "-7.9378" in out and "exo mass 20.70 kg" in out


def test_dynamics_prints_m_b_and_g_as_its_help_says(capsys):
    with pytest.raises(SystemExit):
        main(["dynamics", "--help"])
    assert "M, b, g" in capsys.readouterr().out
    # at rest b = 0; with the left hip turning at 1 rad/s b is the
    # Coriolis/centrifugal term, nonzero
    assert main(["dynamics", "--v", "0", "1", "0", "0", "0"]) == 0
    out = capsys.readouterr().out
    line = next(ln for ln in out.splitlines() if ln.startswith("b [Nm]"))
    b = [float(x) for x in line.split("[")[-1].rstrip("]").split()]
    assert len(b) == 5 and max(abs(x) for x in b) > 0.01
    assert main(["dynamics"]) == 0
    line = next(ln for ln in capsys.readouterr().out.splitlines()
                if ln.startswith("b [Nm]"))
    assert all(float(x) == 0.0 for x in line.split("[")[-1].rstrip("]").split())


def test_bad_choice_names_the_flag_and_choices(capsys):
    with pytest.raises(SystemExit) as e:
        main(["dynamics", "--side", "middle"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "--side" in err and "'left'" in err and "'right'" in err


def test_no_command_prints_help(capsys):
    assert main([]) == 2
    assert "COMMAND" in capsys.readouterr().out


# -- help without Drake ---------------------------------------------------------------
HEAVY = ("pydrake", "numba", "scipy", "matplotlib", "dask", "pandas")


def test_help_of_every_command_imports_no_drake_or_numba():
    """``exo-drake --help`` and each ``exo-drake COMMAND --help`` build the
    parser from the standard library and the port contract alone: none of
    Drake, numba, scipy, matplotlib, Dask or pandas is imported (what made
    them take 4.5-9.8 s)."""
    code = (
        "import sys\n"
        "from exo_drake.cli.main import SUBCOMMANDS, main\n"
        "out = {}\n"
        "for argv in [[]] + [[c] for c in SUBCOMMANDS]:\n"
        "    try:\n"
        "        main([*argv, '--help'])\n"
        "    except SystemExit as e:\n"
        "        assert e.code == 0, (argv, e.code)\n"
        f"heavy = sorted({{m.split('.')[0] for m in sys.modules}} & set({HEAVY!r}))\n"
        "print('HEAVY', heavy, len(SUBCOMMANDS))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    # 15 commands: the paper's 10, export, x2-bridge, sim-x2-can, keygen and
    # kernels
    assert r.stdout.strip().splitlines()[-1] == "HEAVY [] 15"


# -- a field given twice ------------------------------------------------------------
def _args(*argv):
    return build_parser().parse_args(list(argv))


@pytest.mark.parametrize("argv, both", [
    (["simulate", "--duration", "6", "--set", "duration=4"],
     ("--set duration=4", "--duration 6")),
    (["simulate", "--mode", "haptic", "--set", "controller.mode=transparent"],
     ("--set controller.mode=transparent", "--mode haptic")),
    (["simulate", "--set", "duration=4", "--set", "duration=5"],
     ("--set duration=4", "--set duration=5")),
    (["sim-hardware", "--lcm-url", "memq://", "--set", "lcm_url=memq://x"],
     ("--set lcm_url=memq://x", "--lcm-url memq://")),
])
def test_a_field_given_twice_is_an_error_naming_both(argv, both):
    with pytest.raises(SystemExit) as e:
        resolve.resolve_scenario(_args(*argv), command=argv[0])
    msg = str(e.value)
    assert msg.startswith(f"exo-drake {argv[0]}: error: ") and "\n" not in msg
    assert all(b in msg for b in both) and "give it once" in msg


def test_a_key_within_another_refines_it_in_any_order():
    for argv in (["--controller", "simplified", "--controller-form", "diagram"],
                 ["--set", "controller.form=diagram", "--controller",
                  "simplified"]):
        sc = resolve.resolve_scenario(_args("simulate", *argv))
        assert (sc.controller.kind, sc.controller.form) == ("simplified",
                                                            "diagram")
    # a subject refined: the light subject's height, another body mass
    sc = resolve.resolve_scenario(_args(
        "simulate", "--set", "subject.body_mass=80", "--set", "subject=light"))
    assert sc.subject.body_mass == 80.0 and sc.subject.name == "light"


def test_a_field_the_experiment_sets_is_refused(tmp_path, capsys):
    for field in ("controller=wecc", "mode=haptic", "seed=3", "subject=light",
                  "controller.kind=simplified"):
        out = tmp_path / "unused"
        assert main(["experiment", "transparency", "--out", str(out),
                     "--set", field]) == 2
        err = capsys.readouterr().err
        assert err.startswith(f"exo-drake experiment: error: --set {field}: ")
        assert "is set by" in err and not out.exists()


def test_sweep_set_duration_is_the_trials_duration(tmp_path, monkeypatch):
    """``sweep --set duration=4`` runs 4 s trials: the command's own 10 s
    default applies only when the command line leaves the field out (it
    used to be applied after --set and win)."""
    seen = {}

    def fake_run(cfg, trials, out):
        seen["cfg"], seen["trials"] = cfg, trials
        return argparse.Namespace(out_dir=tmp_path, interrupted=False,
                                  failed=0)
    monkeypatch.setattr(sweep_cmd, "run_sweep", fake_run)
    grid = ["--grid", "cuffs.thigh.stiffness=1000,2000", "--jobs", "1", "-q"]
    for argv, want in ((["--set", "duration=4"], 4.0), ([], 10.0),
                       (["--duration", "3"], 3.0)):
        out = tmp_path / f"s{want:g}"
        assert main(["sweep", "--out", str(out), *grid, *argv]) == 0
        assert seen["cfg"].duration == want
        assert {t.scenario.duration for t in seen["trials"]} == {want}
        assert len(seen["trials"]) == 2
    with pytest.raises(SystemExit) as e:
        main(["sweep", "--out", str(tmp_path / "x"), *grid, "--duration", "3",
              "--set", "duration=4"])
    assert "give it once" in str(e.value)
