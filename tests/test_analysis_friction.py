"""Friction identification on the simulated hanging exo (Section II-C).

Shortened experiment to keep the test fast: chirps of T = 12 s (instead of
60 s) at two of the paper's amplitudes, 10 and 15 Nm, per leg. Eq. 12 then
sweeps the same 0..6 Hz range, only faster.
"""

import numpy as np
import pytest

from exo_drake.experiments.friction.checks import FrictionCheckError
from exo_drake.experiments.friction.chirp import chirp_torque
from exo_drake.experiments.friction.identification import (FrictionData,
                                                           identify_friction,
                                                           lowpass_zero_phase,
                                                           nine_point_derivative)
from exo_drake.experiments.friction.csv_log import (load_friction_csv,
                                                    save_friction_csv)
from exo_drake.config.params import JOINT_NAMES

pytestmark = pytest.mark.slow  # closed-loop simulations: -m 'not slow' skips

@pytest.fixture(scope="module")
def rig(friction_rig):
    return friction_rig


def test_recovers_simulated_coefficients(params, rig):
    for leg, data in rig.items():
        res = identify_friction(data, params)
        assert set(res.fits) == {f"{leg}_hip", f"{leg}_knee"}
        for name, fit in res.fits.items():
            k = JOINT_NAMES.index(name)
            c0, c1 = params.drive.coulomb[k], params.drive.viscous[k]
            # Issue 5: within 10 % and R² > 0.9.
            assert fit.c0 == pytest.approx(c0, rel=0.10), name
            assert fit.c1 == pytest.approx(c1, rel=0.10), name
            assert fit.r2 > 0.9, name
            assert fit.n_samples > 1000


def test_rotor_inertia_matters(params, rig):
    # Without the 1.87 kg m² apparent rotor inertia in M, I_r q̈ becomes an
    # unmodelled torque: the fit degrades below the paper's R² and c1 is off
    # -- so far that the fit's own checks refuse it (R² < 0.8, c1 < 0)
    with pytest.raises(FrictionCheckError, match="left_knee: R² = 0.44"):
        identify_friction(rig["left"], params, include_rotor=False)
    res = identify_friction(rig["left"], params, include_rotor=False,
                            force=True)
    knee = res.fits["left_knee"]
    assert knee.r2 < 0.8
    assert abs(knee.c1 / params.drive.viscous[1] - 1) > 0.3
    assert any("negative friction" in w for w in res.warnings)


def test_csv_roundtrip_without_velocities(params, rig, tmp_path):
    # A user's log with only positions and torques: velocities come from the
    # nine-point difference; the fit must still be within 10 %.
    d = rig["right"]
    path = save_friction_csv(tmp_path / "chirp.csv",
                             FrictionData(d.t, d.q, d.tau_motor, None, None,
                                          d.segment))
    back = load_friction_csv(path)
    assert back.v is None
    assert np.allclose(back.q, d.q, atol=1e-8)
    assert np.array_equal(back.segment, d.segment)
    res = identify_friction(back, params)
    for name, fit in res.fits.items():
        k = JOINT_NAMES.index(name)
        assert fit.c0 == pytest.approx(params.drive.coulomb[k], rel=0.10)
        assert fit.c1 == pytest.approx(params.drive.viscous[k], rel=0.10)


def test_csv_missing_column_is_a_clear_error(tmp_path):
    p = tmp_path / "bad.csv"
    p.write_text("t,q_LH\n0,0\n")
    with pytest.raises(ValueError, match="missing columns"):
        load_friction_csv(p)


def test_chirp_and_nine_point_difference():
    # Eq. 12 at t = sqrt(T/12): phase 6π t²/T = π/2 -> full amplitude.
    T = 60.0
    assert chirp_torque(np.sqrt(T / 12.0), 7.5, T) == pytest.approx(7.5)
    # The nine-point stencil is exact for polynomials up to degree 8.
    dt = 0.01
    t = np.arange(50) * dt
    d = nine_point_derivative(t ** 7, dt)
    assert np.isnan(d[:4]).all() and np.isnan(d[-4:]).all()
    assert d[4:-4] == pytest.approx(7 * t[4:-4] ** 6, rel=1e-8, abs=1e-12)
    # The 10 Hz zero-phase low-pass keeps a 1 Hz sine unshifted in phase.
    t = np.arange(3000) * 0.003
    x = np.sin(2 * np.pi * t)
    y = lowpass_zero_phase(x, 0.003, 10.0)
    mid = slice(500, 2500)
    assert np.max(np.abs(y[mid] - x[mid])) < 1e-3
