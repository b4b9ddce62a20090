"""Parameter loading and validation (issue: foundation, item 3)."""

import math

import pytest

from exo_drake.config.params import (DEFAULT_PARAMS_FILE, ExoParams,
                                     ParamError, load_params)


def test_defaults_match_the_paper():
    p = load_params()
    # Table II.
    assert p.inertials.backpack.mass == 10.3
    assert p.inertials.lower_thigh.inertia == 0.005901
    # Table III mapped to [LH, LK, RH, RK]: the table lists LH, RH, LK, RK.
    assert p.drive.coulomb == [5.01, 4.30, 3.26, 4.45]
    assert p.drive.viscous == [4.58, 3.25, 4.67, 5.16]
    # Table II: 1.246e-4 * 122.5^2 = 1.87 kg m^2 apparent rotor inertia.
    assert p.drive.apparent_inertia == pytest.approx(1.87, abs=5e-3)
    # Table IV and V.
    assert (p.virtual_mass_double.backpack, p.virtual_mass_double.shank) == (3.5, 0.87)
    assert p.haptic.knee_stance.q_star_deg == -45.0
    # Exo mass: 10.3 + 2 * (0.7 + 2.14 + 0.64 + 0.47 + 1.25) = 20.7 kg.
    assert p.exo_mass == pytest.approx(20.7)


def test_default_yaml_equals_defaults():
    # The shipped YAML restates the dataclass defaults with citations.
    assert load_params(DEFAULT_PARAMS_FILE) == ExoParams()


def _write(tmp_path, text):
    f = tmp_path / "p.yaml"
    f.write_text(text)
    return f


@pytest.mark.parametrize("text, field", [
    ("inertials:\n  upper_thigh:\n    mass: -0.7\n", "inertials.upper_thigh.mass"),
    ("inertials:\n  foot:\n    inertia: 0.0\n", "inertials.foot.inertia"),
    ("inertials:\n  backpack:\n    inertia: -0.2\n", "inertials.backpack.inertia"),
    ("geometry:\n  thigh_length: 0.29\n", "geometry.thigh_length"),
    ("geometry:\n  shank_length: 0.51\n", "geometry.shank_length"),
    ("limits:\n  torque_max: -1\n", "limits.torque_max"),
    ("gait:\n  f_lim_mode: sometimes\n", "gait.f_lim_mode"),
])
def test_bad_values_name_the_field(tmp_path, text, field):
    with pytest.raises(ParamError, match=field.replace(".", r"\.")):
        load_params(_write(tmp_path, text))


def test_length_error_states_allowed_range(tmp_path):
    with pytest.raises(ParamError, match=r"\[0\.3, 0\.5\] m"):
        load_params(_write(tmp_path, "geometry:\n  thigh_length: 0.6\n"))


def test_unknown_key_is_an_error(tmp_path):
    with pytest.raises(ParamError, match="thigh_lenght"):
        load_params(_write(tmp_path, "geometry:\n  thigh_lenght: 0.4\n"))


def test_missing_file_is_an_error(tmp_path):
    with pytest.raises(ParamError, match="does not exist"):
        load_params(tmp_path / "nope.yaml")


def test_partial_file_keeps_defaults(tmp_path):
    p = load_params(_write(tmp_path, "geometry:\n  thigh_length: 0.42\n"))
    assert p.geometry.thigh_length == 0.42
    assert p.geometry.shank_length == 0.40


def test_subject_fit_copy_is_validated():
    p = load_params()
    q = p.with_link_lengths(thigh=0.45, shank=0.41)
    assert (q.geometry.thigh_length, p.geometry.thigh_length) == (0.45, 0.39)
    with pytest.raises(ParamError, match="geometry.shank_length"):
        p.with_link_lengths(thigh=0.4, shank=0.2)


def test_plausibility_ranges_and_their_derivations():
    p = load_params()
    pl = p.plausibility
    # CORC config/x2_params.yaml: max_velocity 4.5, max_torque 100
    assert (pl.joint_speed_shutdown, pl.drive_torque_shutdown) == (4.5, 100.0)
    assert pl.joint_speed_shutdown > p.limits.velocity_peak == 3.2
    # a full-scale (-80 -> +80 Nm) step through the transmission against a
    # locked link: d tau/dt(0+) = d * 160 / J = 237 * 160 / 1.87 Nm/s, and
    # the change within one 3 ms period stays below 60 Nm = rate * period
    j, k, d = (p.drive.apparent_inertia, p.drive.transmission_stiffness,
               p.drive.transmission_damping)
    assert d * 160.0 / j == pytest.approx(20_300, rel=0.01)
    x, xd, tau0 = 0.0, 0.0, 0.0
    h = 1e-6
    for _ in range(3000):            # 3 ms, explicit Euler at 1 us
        xdd = (160.0 - k * x - d * xd) / j
        xd += h * xdd
        x += h * xd
    assert 55.0 < k * x + d * xd - tau0 < pl.joint_torque_rate_max * 0.003
    # a rigid body toppling from upright about its feet at the pitch limit
    omega = math.sqrt(3 * 9.81 / 1.74 * (1 - math.cos(pl.pitch_max)))
    assert omega == pytest.approx(3.3, abs=0.05) and omega < pl.pitch_rate_max
    # 2 x (150 kg + 22 kg) x g per foot
    assert pl.grf_vertical_max == pytest.approx(2 * 172 * 9.81, abs=30)


@pytest.mark.parametrize("text, field", [
    ("plausibility: {joint_speed_shutdown: 3.0}\n",
     "plausibility.joint_speed_shutdown"),     # below the hardware peak
    ("plausibility: {drive_torque_shutdown: 70.0}\n",
     "plausibility.drive_torque_shutdown"),    # at or below the 80 Nm limit
    ("plausibility: {grf_vertical_min: 10.0}\n", "plausibility.grf_vertical_min"),
    ("plausibility: {enabled: maybe}\n", "plausibility.enabled"),
])
def test_bad_plausibility_names_the_field(tmp_path, text, field):
    f = tmp_path / "p.yaml"
    f.write_text(text)
    with pytest.raises(ParamError, match=field.replace(".", r"\.")):
        load_params(f)


@pytest.mark.parametrize("text, needle", [
    ("control_period: fast\n",
     "control_period: cannot read 'fast' (could not convert string to float"),
    ("limits: {torque_max: [1, 2\n", "YAML syntax error at line 2, column 1"),
    ("limitz: 3\n", "limitz: unknown field"),
])
def test_yaml_errors_name_the_field(tmp_path, text, needle):
    f = tmp_path / "p.yaml"
    f.write_text(text)
    with pytest.raises(ParamError) as e:
        load_params(f)
    assert needle in str(e.value) and str(f) in str(e.value)
    assert "\n" not in str(e.value)
