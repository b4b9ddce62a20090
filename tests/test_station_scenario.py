"""Scenario loading (hardware_sim style), validation and subjects."""

import copy
import pickle

import numpy as np
import pytest

from exo_drake.station.anthropometry import fitted_link_lengths
from exo_drake.experiments.batch.sweep import (SweepConfig, SweepError,
                                               axes_of)
from exo_drake.runs.run_folder import scenario_text
from exo_drake.config.scenario import (DEFAULT_SCENARIO_FILE, SHORTHANDS,
                                       SHORTHAND_FIELDS, Scenario,
                                       ScenarioError, load_scenario,
                                       load_subjects, scenario_to_yaml)

# models/scenarios/default.yaml before the scenario embedded Drake's
# config structs (the scenario.yaml of every run folder written then).
FLAT_DEFAULT = """
subject: {name: mean, body_mass: 71.6, height: 1.74, thigh_length: 0.426,
          shank_length: 0.428}
controller: wecc
mode: transparent
drive: 'on'
drive_model: compliant
speed_kmh: 1.1
step_time: 1.5
duration: 10.0
time_step: 0.0015
seed: 0
contact: {friction: 0.8, stiffness: 200000.0, relaxation_time: 0.01,
          sole_friction: 0.8, sole_stiffness: 100000.0,
          sole_relaxation_time: 0.01}
params_file: ''
visualize: false
record_html: ''
"""


def test_default_file_equals_builtin_defaults():
    assert load_scenario(DEFAULT_SCENARIO_FILE) == Scenario()
    assert DEFAULT_SCENARIO_FILE.read_text().endswith(
        scenario_to_yaml(Scenario()).split("visualization:\n")[1])
    s = Scenario()
    # Section IV: WECC transparency, 1.1 km/h, 40 bpm.
    assert (s.controller.kind, s.controller.mode, s.drive) == (
        "wecc", "transparent", "on")
    assert (s.controller.form, s.controller_name) == ("fused", "wecc")
    assert s.speed == pytest.approx(1.1 / 3.6)
    assert s.step_time == 1.5
    # The plant the station always built: discrete 1.5 ms, SAP, point
    # contact (tests/test_time_step.py picks the step).
    c = s.plant_config
    assert (c.time_step, c.discrete_contact_approximation,
            c.contact_model) == (0.0015, "sap", "point")
    assert s.lcm_buses["default"].lcm_url == "memq://null"


def test_overrides_apply_in_order_and_keep_other_fields():
    s = load_scenario(None, ["cuffs.thigh.stiffness=4000", "drive=no-drive",
                             "sensors.grf_mode=insole", "drive=on",
                             "subject.body_mass=80"])
    assert s.cuffs.thigh.stiffness == 4000.0
    assert s.cuffs.thigh.damping == Scenario().cuffs.thigh.damping
    assert s.drive == "on"  # "on" stays a string (not YAML's boolean)
    assert s.sensors.grf_mode == "insole"
    assert s.subject.body_mass == 80.0 and s.subject.height == 1.74


def test_named_subjects_span_the_cohort():
    subs = load_subjects()
    assert sorted(subs) == ["heavy", "light", "mean"]
    m = np.array([subs[n].body_mass for n in ("light", "mean", "heavy")])
    h = np.array([subs[n].height for n in ("light", "mean", "heavy")])
    # Section IV: 71.6 ± 12.9 kg, 174 ± 1.7 cm -> mean and ±1 SD.
    np.testing.assert_allclose(m, [58.7, 71.6, 84.5])
    np.testing.assert_allclose(h, [1.723, 1.740, 1.757])
    for sub in subs.values():
        # Fitted exo links = Drillis & Contini 0.245 H / 0.246 H (mm).
        assert (sub.thigh_length, sub.shank_length) == fitted_link_lengths(
            sub.height)
        assert 0.3 <= sub.thigh_length <= 0.5
    s = load_scenario(None, ["subject=heavy"])
    assert s.subject == subs["heavy"]


@pytest.mark.parametrize("override, field", [
    ("speed_kmh=0", "speed_kmh"),
    ("time_step=0.002", "plant_config.time_step"),  # does not divide 3 ms
    ("drive=off", "drive"),
    ("controller=pid", "controller"),
    ("mode=fast", "controller.mode"),
    ("subject.body_mass=10", "subject.body_mass"),
    ("subject.thigh_length=0.55", "subject.thigh_length"),
    ("sensors.grf_mode=plates", "sensors.grf_mode"),
    ("cuffs.shank.stiffness=-1", "cuffs.shank.stiffness"),
    ("person.motion=run", "person.motion"),
    ("subject=giant", "subject"),
    ("nonsense=1", "nonsense"),
    ("seed=1.5", "seed"),
])
def test_bad_values_name_the_field(override, field):
    with pytest.raises(ScenarioError, match=field):
        load_scenario(None, [override])


def test_yaml_round_trip(tmp_path):
    """Every section, Drake's structs included, written and read back:
    a field of each (non-default) survives, and the text is the same."""
    s = load_scenario(None, [
        "subject=light", "seed=3", "sensors.imu_rate_bias=0.01",
        "controller=simplified", "controller.haptic_filter_order=2",
        "plant_config.time_step=0.001", "plant_config.penetration_allowance=0.002",
        "simulator_config.target_realtime_rate=1.0",
        "simulator_config.publish_every_time_step=true",
        "lcm_buses.default.lcm_url=udpm://239.255.76.67:7667?ttl=0",
        "lcm_buses.robot.lcm_url=memq://robot",
        "visualization.publish_contacts=true",
        "visualization.default_illustration_color.rgba=[0.1, 0.2, 0.3, 1.0]"])
    f = tmp_path / "resolved.yaml"
    f.write_text(scenario_to_yaml(s))
    back = load_scenario(f)
    assert back == s and scenario_to_yaml(back) == f.read_text()
    assert (back.controller.kind, back.controller.haptic_filter_order,
            back.plant_config.time_step,
            back.plant_config.penetration_allowance,
            back.simulator_config.target_realtime_rate,
            back.simulator_config.publish_every_time_step,
            back.lcm_buses["default"].lcm_url, back.lcm_buses["robot"].lcm_url,
            back.visualization.publish_contacts,
            list(back.visualization.default_illustration_color.rgba)) == (
        "simplified", 2, 0.001, 0.002, 1.0, True,
        "udpm://239.255.76.67:7667?ttl=0", "memq://robot", True,
        [0.1, 0.2, 0.3, 1.0])
    assert back != Scenario()
    # Drake's structs do not pickle; a scenario does (through its YAML:
    # the workers of experiments and sweeps receive it), and so copies.
    again = pickle.loads(pickle.dumps(s))
    assert again == s and again.plant_config is not s.plant_config
    assert list(copy.deepcopy(s).lcm_buses) == ["default", "robot"]


@pytest.mark.parametrize("text, message", [
    ("plant_config: {time_step: -1}",
     "plant_config.time_step: must be in [0.0001, 0.005] s, got -1"),
    ("plant_config: {discrete_contact_approximation: foo}",
     "plant_config.discrete_contact_approximation: must be one of ['sap', "
     "'similar', 'lagged', 'tamsi'], got 'foo'"),
    ("plant_config: {contact_model: hydroelastic}",
     "plant_config.contact_model: must be one of ['point']"),
    ("plant_config: {time_step: fast}", "plant_config.time_step: cannot read "
                                        "'fast'"),
    ("plant_config: {step: 0.001}", "plant_config.step: unknown field"),
    ("simulator_config: {integration_scheme: rk9}",
     "simulator_config.integration_scheme: must be one of ["),
    ("simulator_config: {start_time: 1.0}", "simulator_config.start_time: "
                                            "must be 0"),
    ("simulator_config: {target_realtime_rate: -1}",
     "simulator_config.target_realtime_rate: must be in [0, 1000]"),
    ("lcm_buses: {default: {lcm_url: 'http://x'}}",
     "lcm_buses.default.lcm_url: must be udpm://"),
    ("lcm_buses: {default: {channel_suffix: _SIM}}",
     "lcm_buses.default.channel_suffix: must be ''"),
    ("visualization: {publish_inertia: true}",
     "visualization.publish_inertia: must be false"),
    ("visualization: {lcm_bus: other}",
     "visualization.lcm_bus: must be one of ['default']"),
    ("controller: {kind: pid}",
     "controller.kind: must be one of ['wecc', 'simplified'], got 'pid'"),
    ("controller: {kind: simplified, solver: drake}",
     "controller.estimator, controller.solver: options of the WECC "
     "controller"),
    ("controller: {estimator: {inertia: acceleration}}",
     "controller.estimator.inertia: must be one of"),
    ("controller: {colour: red}", "controller.colour: unknown field"),
    ("duration: [1, 2]", "duration: cannot read"),
    ("visualize: true", "visualize: no longer a scenario field"),
    ("duration: 10\n  bad: indent", "YAML syntax error at line 2"),
])
def test_bad_file_field_is_one_line_naming_it(tmp_path, text, message):
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    with pytest.raises(ScenarioError) as e:
        load_scenario(f)
    assert message in str(e.value) and "\n" not in str(e.value), str(e.value)


@pytest.mark.parametrize("shorthand, fields", [
    ("controller=simplified", {"controller.kind": "simplified",
                               "controller.form": "fused",
                               "controller.observer": False}),
    ("controller=none", {"controller.kind": "wecc", "controller.form": "fused",
                         "controller.observer": True}),
    ("controller=wecc", {"controller.kind": "wecc", "controller.form": "fused",
                         "controller.observer": False}),
    ("mode=haptic", {"controller.mode": "haptic"}),
    ("time_step=0.001", {"plant_config.time_step": 0.001}),
    ("lcm_url=udpm://239.255.76.67:7667?ttl=0",
     {"lcm_buses.default.lcm_url": "udpm://239.255.76.67:7667?ttl=0"}),
])
def test_shorthands_set_the_typed_fields(shorthand, fields):
    s = load_scenario(None, [shorthand])
    long_form = load_scenario(None, [f"{k}={v}" for k, v in fields.items()])
    assert s == long_form
    for key, want in fields.items():
        node = s
        for part in key.split("."):
            node = node[part] if isinstance(node, dict) else getattr(node, part)
        assert node == want, key
    assert set(SHORTHAND_FIELDS) == set(SHORTHANDS)


def test_shorthands_keep_the_other_controller_fields():
    # controller=none on a scenario with a measured-inertia estimator and
    # haptic mode: only kind, form and observer change.
    s = load_scenario(None, ["controller.estimator.inertia=measured",
                             "mode=haptic", "controller=none"])
    assert (s.controller.estimator.inertia, s.controller.mode,
            s.controller.observer, s.controller_name) == (
        "measured", "haptic", True, "none")
    # a later shorthand wins over an earlier one
    assert load_scenario(None, ["controller=simplified",
                                "controller=wecc"]).controller.kind == "wecc"


def test_an_old_flat_run_folder_loads_through_the_shorthands(tmp_path):
    f = tmp_path / "scenario.yaml"
    f.write_text(FLAT_DEFAULT)
    assert load_scenario(f) == Scenario()
    # a sweep resuming such a folder compares it as the loader reads it
    assert scenario_text(f) == scenario_to_yaml(Scenario())
    f.write_text(FLAT_DEFAULT.replace("controller: wecc", "controller: simplified")
                 .replace("mode: transparent", "mode: haptic")
                 .replace("time_step: 0.0015", "time_step: 0.001"))
    s = load_scenario(f)
    assert (s.controller.kind, s.controller.form, s.controller.mode,
            s.plant_config.time_step) == ("simplified", "fused", "haptic",
                                          0.001)
    f.write_text(FLAT_DEFAULT.replace("record_html: ''", "record_html: a.html"))
    with pytest.raises(ScenarioError, match="record_html: no longer a "
                                            "scenario field"):
        load_scenario(f)


@pytest.mark.parametrize("grid, sets, clash", [
    (["controller=wecc,simplified", "controller.kind=wecc,simplified"], [],
     "swept twice"),
    (["mode=transparent,haptic", "controller.mode=transparent,haptic"], [],
     "swept twice"),
    (["time_step=0.001,0.0015"], ["plant_config.time_step=0.001"],
     "also swept"),
    (["subject.body_mass=60,80"], ["subject=light"], "also swept"),
])
def test_a_sweep_sets_a_field_once_whichever_spelling(grid, sets, clash):
    with pytest.raises(SweepError, match=clash):
        axes_of(SweepConfig(grid=tuple(grid), overrides=tuple(sets)))
    ok = axes_of(SweepConfig(grid=("controller.mode=transparent,haptic",
                                   "time_step=0.001,0.0015")))
    assert [a.field for a in ok] == ["controller.mode", "time_step"]
