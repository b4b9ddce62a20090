"""The `exo-drake` command line: dispatch and clear errors for bad flags."""

import pytest

from exo_drake.cli.main import main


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
