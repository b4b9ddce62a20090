"""The `exo-drake` command line: dispatch and clear errors for bad flags."""

import pytest

from exo_drake.cli.main import main


def test_dynamics_prints_standing_gravity(capsys):
    assert main(["dynamics"]) == 0
    out = capsys.readouterr().out
    # Standing on the left leg: backpack row -7.938 Nm (tests/test_dynamics.py).
    assert "-7.9378" in out and "exo mass 20.70 kg" in out


def test_bad_choice_names_the_flag_and_choices(capsys):
    with pytest.raises(SystemExit) as e:
        main(["dynamics", "--side", "middle"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "--side" in err and "'left'" in err and "'right'" in err


def test_no_command_prints_help(capsys):
    assert main([]) == 2
    assert "COMMAND" in capsys.readouterr().out
