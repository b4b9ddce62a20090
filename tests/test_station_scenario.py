"""Scenario loading (hardware_sim style), validation and subjects."""

import numpy as np
import pytest

from exo_drake.station.anthropometry import fitted_link_lengths
from exo_drake.station.scenario import (DEFAULT_SCENARIO_FILE, Scenario,
                                        ScenarioError, load_scenario,
                                        load_subjects, scenario_to_yaml)


def test_default_file_equals_builtin_defaults():
    assert load_scenario(DEFAULT_SCENARIO_FILE) == Scenario()
    s = Scenario()
    # Section IV: WECC transparency, 1.1 km/h, 40 bpm.
    assert (s.controller, s.mode, s.drive) == ("wecc", "transparent", "on")
    assert s.speed == pytest.approx(1.1 / 3.6)
    assert s.step_time == 1.5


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
    ("time_step=0.002", "time_step"),     # does not divide 3 ms
    ("drive=off", "drive"),
    ("controller=pid", "controller"),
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
    s = load_scenario(None, ["subject=light", "seed=3", "sensors.imu_rate_bias=0.01"])
    f = tmp_path / "resolved.yaml"
    f.write_text(scenario_to_yaml(s))
    assert load_scenario(f) == s
