"""Steps 3-5 of the walking reference (:mod:`exo_drake.station.gait_reference`):
the smooth gait nearest the data's whose stance feet stay put.

``scipy.optimize.least_squares`` (MINPACK's Levenberg-Marquardt, analytic
Jacobian) of band-limited corrections of thigh, knee and foot-pitch curves
(``CORRECTION_HARMONICS``) and a step-periodic hip path (``HIP_HARMONICS``);
residuals in :class:`WalkFit` (weights ``W_*``), stopped at ``FIT_TOL``.
The shipped subjects' solutions are cached in ``models/gait_fits.yaml``,
keyed by :func:`fit_key` (docs/history.md).
"""

import dataclasses as dc
import functools
import hashlib
import json

import numpy as np
import yaml

from exo_drake.config.params import MODELS_DIR

FIT_CACHE_FILE = MODELS_DIR / "gait_fits.yaml"
# The least-squares fit of steps 3-5: samples per stride, harmonics of the
# angle corrections (per stride) and of the hip path (per step), weights of
# the angle deviation [1/rad], of the corrections' smoothness and of the
# stance-foot, clearance and knee-stop constraints [1/m, 1/rad].
OPT_SAMPLES = 300
CORRECTION_HARMONICS = 10
HIP_HARMONICS = 10
W_DEV, W_RIDGE, W_FOOT = 1.0, 0.02, 300.0
W_HIP_V, W_HIP_A = 1.0, 0.1   # per m/s of the hip's horizontal rate, per m/s^2 vertical
# Weight of the corrections' rates [s/rad = 1/(rad/s)]: a correction of 1
# rad/s costs as much as one of 0.3 rad. The person adapts the data's
# pattern to the footplate slowly (more flexion held over the swing for
# the plate's clearance), not with faster joints: without it the
# clearance makes the terminal-swing knee extend at 2.39 rad/s (ankle 2.66)
# against the data's own 2.06 rad/s peak; with it 1.97 (ankle 1.93), the
# other features within 1.5 deg and 1.5 % of the cycle.
W_RATE = 0.3
FIT_TOL = 1e-12   # relative change of the cost (and of the step) at the stop


def s5(s):
    """Minimum-jerk blend 0 -> 1 with zero 1st and 2nd derivatives at 0, 1."""
    s = np.clip(s, 0.0, 1.0)
    return s ** 3 * (10.0 - 15.0 * s + 6.0 * s * s)


def fourier_basis(phi, k: int, cycles: int, derivative: int = 0) -> np.ndarray:
    """[1, cos, sin, ...] of ``k`` harmonics of ``cycles`` per unit phase
    (or their ``derivative``-th derivative in phase)."""
    cols = [np.full_like(phi, 1.0 if derivative == 0 else 0.0)]
    for j in range(1, k + 1):
        om = 2 * np.pi * j * cycles
        w = om * phi
        c, s = np.cos(w), np.sin(w)
        if derivative == 0:
            cols += [c, s]
        elif derivative == 1:
            cols += [-om * s, om * c]
        else:
            cols += [-om * om * c, -om * om * s]
    return np.stack(cols, axis=-1)


def rot(psi, r):
    """Rotate the foot-frame point r = (x, z) by foot pitch psi (toes up)."""
    c, s = np.cos(psi), np.sin(psi)
    return np.stack([r[0] * c - r[1] * s, r[0] * s + r[1] * c], axis=-1)


@dc.dataclass
class WalkFit:
    """The least-squares problem of steps 3-5 on the phase grid ``phi``
    (one stride, ``OPT_SAMPLES``), for one leg (the other is the same half
    a stride later). Parameters: the corrections of the thigh, knee and
    stance foot-pitch curves (stride harmonics), the hip path's x (its mean
    the belt speed) and z (step harmonics), and the footprint's x."""

    phi: np.ndarray
    thigh: np.ndarray            # the data's curves (steps 1-2)
    knee: np.ndarray
    pitch: np.ndarray            # the stance foot pitch (dead band)
    speed: float                 # m/s
    period: float                # s, one stride
    fk: object                   # (thigh, knee, pitch) -> ankle, heel, toe
    lengths: tuple               # thigh, shank [m]
    heel: np.ndarray             # the footplate's heel and toe in the foot
    toe: np.ndarray              # frame [x, z] (m)
    heel_pts: np.ndarray         # stance samples on the heel (or flat)
    toe_pts: np.ndarray          # stance samples on the toe (or flat)
    swing: np.ndarray
    clear: np.ndarray            # swing clearance of the swing samples [m]
    knee_min: float              # rad, the knee stop (flexion at least)
    z0: float                    # the start's hip height [m]

    def __post_init__(self):
        kc, kh = CORRECTION_HARMONICS, HIP_HARMONICS
        self.Bc = fourier_basis(self.phi, kc, 1)           # stride period
        self.Dc = fourier_basis(self.phi, kc, 1, derivative=1) / self.period
        self.Bh = fourier_basis(self.phi, kh, 2)           # step period
        self.Dh = fourier_basis(self.phi, kh, 2, derivative=1) / self.period
        self.Ah = fourier_basis(self.phi, kh, 2, derivative=2) / self.period ** 2
        nc, nh = self.Bc.shape[1], self.Bh.shape[1]
        self.t = self.phi * self.period
        # harmonic-number ridge: the corrections stay smooth
        self.ridge = np.concatenate([[0.0], np.repeat(np.arange(1, kc + 1), 2)])
        self.sl = {"th": slice(0, nc), "kn": slice(nc, 2 * nc),
                   "ps": slice(2 * nc, 3 * nc),
                   "x": slice(3 * nc, 3 * nc + nh - 1),
                   "z": slice(3 * nc + nh - 1, 3 * nc + 2 * nh - 1)}
        self.n_par = 3 * nc + 2 * nh - 1 + 1          # + the footprint x

    def start(self) -> np.ndarray:
        """The data, the hip at the height the stance leg gives it."""
        par = np.zeros(self.n_par)
        par[self.sl["z"].start] = self.z0
        return par

    def unpack(self, par):
        """(thigh, knee, foot pitch, hip x, hip z, footprint x)."""
        sl, Bc, Bh = self.sl, self.Bc, self.Bh
        return (self.thigh + Bc @ par[sl["th"]], self.knee + Bc @ par[sl["kn"]],
                self.pitch + Bc @ par[sl["ps"]],
                self.speed * self.t + Bh[:, 1:] @ par[sl["x"]],
                Bh @ par[sl["z"]], par[-1])

    def _points(self, par):
        th, kn, ps, hx, hz, x_fp = self.unpack(par)
        _, heel, toe = self.fk(th, kn, ps)
        return th, kn, ps, hx + heel[:, 0], hz + heel[:, 1], \
            hx + toe[:, 0], hz + toe[:, 1], x_fp

    def residuals(self, par) -> np.ndarray:
        sl, Bc, ridge = self.sl, self.Bc, self.ridge
        th, kn, ps, hxw, hzw, txw, tzw, x_fp = self._points(par)
        x_toe = self.heel_back_plus_toe
        return np.concatenate([
            *(W_DEV * (Bc @ par[sl[b]]) for b in ("th", "kn", "ps")),
            *(W_RIDGE * ridge * par[sl[b]] for b in ("th", "kn", "ps")),
            *(W_RATE * (self.Dc @ par[sl[b]]) for b in ("th", "kn", "ps")),
            W_HIP_V * (self.Dh[:, 1:] @ par[sl["x"]]),
            W_HIP_A * (self.Ah @ par[sl["z"]]),
            W_FOOT * (hxw[self.heel_pts] - x_fp), W_FOOT * hzw[self.heel_pts],
            W_FOOT * (txw[self.toe_pts] - x_fp - x_toe),
            W_FOOT * tzw[self.toe_pts],
            W_FOOT * np.minimum(hzw[self.swing] - self.clear, 0.0),
            W_FOOT * np.minimum(tzw[self.swing] - self.clear, 0.0),
            W_FOOT * np.maximum(kn + self.knee_min, 0.0)])

    @property
    def heel_back_plus_toe(self) -> float:
        """The footprint's heel-to-toe length [m]."""
        return float(self.toe[0] - self.heel[0])

    def jacobian(self, par) -> np.ndarray:
        sl, Bc, Bh, m, n = self.sl, self.Bc, self.Bh, len(self.phi), self.n_par
        th, kn, ps, hxw, hzw, txw, tzw, x_fp = self._points(par)
        l1, l2 = self.lengths
        sh_ = th + kn
        # d ankle / d thigh, d knee; d (R(ps) r) / d ps
        dA_th = np.stack([l1 * np.cos(th) + l2 * np.cos(sh_),
                          l1 * np.sin(th) + l2 * np.sin(sh_)], -1)
        dA_kn = np.stack([l2 * np.cos(sh_), l2 * np.sin(sh_)], -1)
        c, s_ = np.cos(ps), np.sin(ps)

        def d_ps(r):
            return np.stack([-r[0] * s_ - r[1] * c, r[0] * c - r[1] * s_], -1)

        def block(rows, cols, values):
            out = np.zeros((rows, n))
            out[:, cols] = values
            return out

        def point_rows(mask, dps, coord, shift_fp):
            J = np.zeros((int(mask.sum()), n))
            J[:, sl["th"]] = (dA_th[mask, coord])[:, None] * Bc[mask]
            J[:, sl["kn"]] = (dA_kn[mask, coord])[:, None] * Bc[mask]
            J[:, sl["ps"]] = (dps[mask, coord])[:, None] * Bc[mask]
            if coord == 0:
                J[:, sl["x"]] = Bh[mask, 1:]
                J[:, -1] = -1.0 if shift_fp else 0.0
            else:
                J[:, sl["z"]] = Bh[mask]
            return W_FOOT * J
        dH, dT = d_ps(self.heel), d_ps(self.toe)
        return np.vstack([
            *(block(m, sl[b], W_DEV * Bc) for b in ("th", "kn", "ps")),
            *(block(len(self.ridge), sl[b], W_RIDGE * np.diag(self.ridge))
              for b in ("th", "kn", "ps")),
            *(block(m, sl[b], W_RATE * self.Dc) for b in ("th", "kn", "ps")),
            block(m, sl["x"], W_HIP_V * self.Dh[:, 1:]),
            block(m, sl["z"], W_HIP_A * self.Ah),
            point_rows(self.heel_pts, dH, 0, True),
            point_rows(self.heel_pts, dH, 1, False),
            point_rows(self.toe_pts, dT, 0, True),
            point_rows(self.toe_pts, dT, 1, False),
            point_rows(self.swing, dH, 1, False)
            * (hzw[self.swing] < self.clear)[:, None],
            point_rows(self.swing, dT, 1, False)
            * (tzw[self.swing] < self.clear)[:, None],
            block(m, sl["kn"], W_FOOT * Bc * (kn + self.knee_min > 0.0)[:, None])])

    def cost(self, par) -> float:
        r = self.residuals(par)
        return float(r @ r)


def fit(problem: WalkFit) -> tuple[np.ndarray, bool]:
    """The least-squares solution of ``problem`` from its start: (the
    parameters, whether the fit converged)."""
    # Here, not at the top: only a fit that is not cached needs
    # scipy.optimize, 25 MB of a trial process (docs/performance.md).
    from scipy.optimize import least_squares  # noqa: PLC0415
    sol = least_squares(problem.residuals, problem.start(),
                        jac=problem.jacobian, method="lm", x_scale="jac",
                        ftol=FIT_TOL, xtol=FIT_TOL, gtol=FIT_TOL,
                        max_nfev=2000)
    return sol.x, bool(sol.success)


def fit_key(*inputs) -> str:
    """A hash of every input of a fit (floats exactly, by their repr), the
    fit's own settings included."""
    settings = (OPT_SAMPLES, CORRECTION_HARMONICS, HIP_HARMONICS, W_DEV,
                W_RIDGE, W_FOOT, W_HIP_V, W_HIP_A, W_RATE)

    def plain(x):
        if dc.is_dataclass(x):
            return {f.name: plain(getattr(x, f.name)) for f in dc.fields(x)}
        if isinstance(x, (list, tuple)):
            return [plain(v) for v in x]
        if isinstance(x, float):
            return repr(x)
        return x
    text = json.dumps(plain([settings, *inputs]), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


@functools.lru_cache(maxsize=1)
def cached_fits() -> dict[str, np.ndarray]:
    """key -> parameters of ``models/gait_fits.yaml`` (floats exactly)."""
    if not FIT_CACHE_FILE.is_file():
        return {}
    raw = yaml.safe_load(FIT_CACHE_FILE.read_text()) or {}
    return {k: np.array([float.fromhex(v) for v in e["x"]])
            for k, e in raw.get("fits", {}).items()}


def solve(problem: WalkFit, key: str) -> tuple[np.ndarray, bool]:
    """The cached solution of the fit ``key`` if there is one, else
    :func:`fit`."""
    x = cached_fits().get(key)
    if x is not None and x.shape == (problem.n_par,):
        return x.copy(), True
    return fit(problem)
