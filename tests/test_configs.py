"""Configs typed, passed whole, checked once (exo_drake.config.checker):
each config is checked once per load, where it is loaded; the controller
factory's config, followed through the code, never reaches the checker; the
checker's messages name the field, the allowed range and the value."""

import sys

import pytest

from exo_drake.cli.experiment import build_config
from exo_drake.cli.main import build_parser
from exo_drake.config import checker
from exo_drake.config.checker import BOOL, number, one_of, ref, rule, vector
from exo_drake.config.controller import ControllerConfig, load_controller_config
from exo_drake.config.params import DEFAULT_PARAMS_FILE, ExoParams, load_params
from exo_drake.config.scenario import DEFAULT_SCENARIO_FILE, load_scenario
from exo_drake.control.factory import make_controller
from exo_drake.experiments.batch.sweep import SweepConfig
from exo_drake.experiments.batch.tune import TuneConfig


def _checks(fn) -> list[str]:
    """The error types of the checker.check calls made while ``fn`` runs
    (a profile hook: every config calls the one checker, whichever way it
    was imported)."""
    seen = []
    code = checker.check.__code__

    def hook(frame, event, arg):
        if event == "call" and frame.f_code is code:
            seen.append(frame.f_locals["error"].__name__)
    sys.setprofile(hook)
    try:
        fn()
    finally:
        sys.setprofile(None)
    return seen


@pytest.mark.parametrize("load, error", [
    (lambda: load_params(), "ParamError"),
    (lambda: load_params(DEFAULT_PARAMS_FILE), "ParamError"),
    (lambda: load_scenario(DEFAULT_SCENARIO_FILE,
                           ["duration=2", "controller=simplified",
                            "controller.form=diagram", "subject=light"]),
     "ScenarioError"),
    (lambda: load_controller_config("kind: simplified\nmode: haptic\n"),
     "ControllerConfigError"),
    (lambda: TuneConfig(masses=("single.thigh",)).validate(), "TuneError"),
    (lambda: SweepConfig(grid=("cuffs.thigh.stiffness=1,2",)).validate(),
     "SweepError"),
    (lambda: build_config(build_parser().parse_args(
        ["experiment", "transparency", "--out", "x", "--duration", "10"])),
     "ExperimentError"),
])
def test_each_config_is_checked_once_per_load(load, error):
    # the scenario's one table holds its controller's rows and Drake's
    # config structs' (no second check of the embedded ControllerConfig)
    assert _checks(load) == [error]


@pytest.mark.parametrize("config", [
    ControllerConfig(), ControllerConfig(form="diagram"),
    ControllerConfig(kind="simplified"),
    ControllerConfig(kind="simplified", form="diagram", mode="haptic"),
    ControllerConfig(observer=True)])
def test_the_factorys_config_never_reaches_the_checker(params, wbd, config):
    # the config and the params were checked where they were loaded; the
    # factory, the Diagram builders, the fused ticks' configs and every
    # block constructor take them as they are
    assert _checks(lambda: make_controller(config, params, dynamics=wbd)) == []


def test_the_checker_names_the_field_the_range_and_the_value():
    p = ExoParams()
    table = (("drive.gear_ratio", number(1)),
             ("geometry.thigh_length", number(0.3, 0.5, unit=" m")),
             ("limits.velocity_max", number(hi=ref("limits.velocity_peak"))),
             ("plausibility.enabled", BOOL),
             ("gait.f_lim_mode", one_of("ratio", "absolute")),
             ("drive.coulomb", vector(4, number(0, 50), names="[LH, LK, RH, RK]")),
             ("control_period", rule(lambda x, c: x > 0, "must be positive")))
    assert checker.check(p, table, ValueError) is p
    for field, value, message in (
            ("drive.gear_ratio", 0.5, "drive.gear_ratio: must be >= 1, got 0.5"),
            ("geometry.thigh_length", float("nan"),
             "geometry.thigh_length: must be in [0.3, 0.5] m, got nan"),
            ("limits.velocity_max", 4.0, "limits.velocity_max: must be <= "
             "limits.velocity_peak=3.2, got 4.0"),
            ("plausibility.enabled", 1,
             "plausibility.enabled: must be true or false, got 1"),
            ("gait.f_lim_mode", "sometimes", "gait.f_lim_mode: must be one "
             "of ['ratio', 'absolute'], got 'sometimes'"),
            ("drive.coulomb", [1.0, 2.0], "drive.coulomb: must have 4 entries "
             "[LH, LK, RH, RK], got 2"),
            ("control_period", -1.0, "control_period: must be positive")):
        bad = ExoParams()
        obj = bad
        *path, last = field.split(".")
        for part in path:
            obj = getattr(obj, part)
        setattr(obj, last, value)
        with pytest.raises(ValueError) as e:
            checker.check(bad, table, ValueError)
        assert str(e.value) == message
    # a bool is no number, an int no float-only field's problem
    with pytest.raises(ValueError, match="got True"):
        checker.check(ExoParams(drive=type(p.drive)(gear_ratio=True)),
                      table[:1], ValueError)
