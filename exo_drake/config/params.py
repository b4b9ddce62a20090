"""Exoskeleton and controller parameters as dataclasses loaded from YAML.

Every default cites its source; ``models/x2_params.yaml`` repeats them with
the same citations. Load with :func:`load_params`, which uses Drake's
``yaml_load_typed`` (unknown keys are an error) and then validates ranges,
raising :class:`ParamError` that names the offending field.

Joint order everywhere: left hip, left knee, right hip, right knee.
"""


import contextlib
import contextvars
import dataclasses as dc
import math
from pathlib import Path
from typing import List

import yaml
from pydrake.common.yaml import yaml_load_typed

MODELS_DIR = Path(__file__).resolve().parents[2] / "models"
DEFAULT_PARAMS_FILE = MODELS_DIR / "x2_params.yaml"

JOINT_NAMES = ("left_hip", "left_knee", "right_hip", "right_knee")
GRAVITY = 9.81  # m/s^2, standard gravity used throughout


class ParamError(ValueError):
    """A parameter is missing, unknown or outside its allowed range."""


@dc.dataclass
class LinkMass:
    """A rigid part: mass [kg], inertia about its CoM (sagittal axis) [kg m^2]
    and the distance of its CoM from the reference joint named by the owner."""

    mass: float = 0.0
    inertia: float = 0.0
    com_offset: float = 0.0


@dc.dataclass
class Backpack:
    """Table II: 10.3 kg, 0.201 kg m^2. CoM 0.25 m up the backpack from the
    hip axis and 0.10 m behind it (authors' public X2 config, provisional)."""

    mass: float = 10.3
    inertia: float = 0.201
    com_up: float = 0.25
    com_forward: float = -0.10


@dc.dataclass
class Inertials:
    """Table II masses/inertias; CoM offsets from the authors' X2 config.

    upper_thigh: offset from the hip; lower_thigh: from the knee (upward);
    upper_shank: from the knee; lower_shank: from the ankle (upward);
    foot: from the ankle along the shank axis, downward (Appendix B lumps the
    foot into the shank in the controller's model).
    """

    backpack: Backpack = dc.field(default_factory=Backpack)
    upper_thigh: LinkMass = dc.field(
        default_factory=lambda: LinkMass(0.7, 0.002197, 0.0811))
    lower_thigh: LinkMass = dc.field(
        default_factory=lambda: LinkMass(2.14, 0.005901, 0.05564))
    upper_shank: LinkMass = dc.field(
        default_factory=lambda: LinkMass(0.64, 0.002346, 0.0908))
    lower_shank: LinkMass = dc.field(
        default_factory=lambda: LinkMass(0.47, 0.0007941, 0.0562))
    foot: LinkMass = dc.field(
        default_factory=lambda: LinkMass(1.25, 0.004441, 0.08834))


@dc.dataclass
class Geometry:
    """Link lengths [m] (authors' X2 config: thigh 0.39, shank 0.40; adjusted
    per subject, Section IV) and foot contact geometry for the simulation."""

    thigh_length: float = 0.39
    shank_length: float = 0.40
    hip_width: float = 0.40  # lateral hip-to-hip distance, visual only
    ankle_height: float = 0.08  # ankle axis above the footplate's underside [m]
    heel_back: float = 0.06  # heel contact point behind the ankle [m]
    toe_forward: float = 0.18  # toe contact point ahead of the ankle [m]
    # The footplate the user's shoe is strapped onto (simulation): the shoe
    # sole rests on its top face, its underside on the ground. A stiff plate
    # with a rubber tread; thickness [m] (our estimate, not a datasheet value).
    footplate_thickness: float = 0.012


@dc.dataclass
class Drive:
    """Maxon EC60 + 1:122.5 harmonic drive (Section II-A, Table II)."""

    gear_ratio: float = 122.5
    rotor_inertia: float = 1.246e-4  # kg m^2, apparent 1.87 kg m^2
    # Table III, mapped to the joint order [LH, LK, RH, RK]. The table lists
    # LH, RH, LK, RK; the authors' public X2 config swaps the two labels --
    # this file follows the paper.
    coulomb: List[float] = dc.field(
        default_factory=lambda: [5.01, 4.30, 3.26, 4.45])  # c0 [Nm]
    viscous: List[float] = dc.field(
        default_factory=lambda: [4.58, 3.25, 4.67, 5.16])  # c1 [Nm s]
    # Smooth sign used by the friction compensation: tanh(v / band) [rad/s].
    sign_band: float = 0.05
    # Transmission compliance between the rotor side (motor, belt, harmonic
    # gear) and the link, where the strain gauges sit (Section II-A), in
    # link-side units: the simulated compliant drive (station/exo_plant.py).
    # Stiffness [Nm/rad]: the order of a harmonic gear of this torque class
    # in its low-torque region (Harmonic Drive's worked torsion example,
    # engineering data 1018854 sec. 4.2: K1 = 6.7e4 Nm/rad below 29 Nm for a
    # 108 Nm gear), softened by the belt stage and the strain-gauged link
    # section in series: 3e4 Nm/rad (a stated estimate; the X2's own value
    # is not published). Damping [Nm s/rad]: damping ratio 0.5 of the rotor
    # against a locked link, 2 x 0.5 x sqrt(3e4 x 1.87) = 237 Nm s/rad. Also
    # not published; strain-wave gears (flexspline hysteresis) and belts are
    # strongly damped, and the X2 ran the paper's controller stably at
    # Table IV's virtual masses (Section III-B), which in this model needs
    # the drive's first mode damped by at least 0.3 (measured: standing on
    # one leg diverges at 0.21 and is quiet at 0.32, docs/results.md
    # "Drive"); 0.5 keeps a margin.
    transmission_stiffness: float = 3.0e4
    transmission_damping: float = 237.0

    @property
    def apparent_inertia(self) -> float:
        return self.rotor_inertia * self.gear_ratio ** 2


@dc.dataclass
class Limits:
    """Section II-A / III-B: 80 Nm, 100 W, 3.0 rad/s (hardware peak 3.2);
    joint ranges hip -40..120 deg, knee -120..0 deg (X2 config)."""

    torque_max: float = 80.0
    power_max: float = 100.0
    velocity_max: float = 3.0
    velocity_peak: float = 3.2
    hip_min_deg: float = -40.0
    hip_max_deg: float = 120.0
    knee_min_deg: float = -120.0
    knee_max_deg: float = 0.0


@dc.dataclass
class Plausibility:
    """Physical ranges of every sensor reading, and the robot-side shutdown
    limits (docs/architecture.md, "Plausibility and robot-side limits").

    The LCM status decoder holds a reading outside them at its last
    plausible value and sets a fault bit (hardware/decoder.py); the robot
    side's command gate shuts the drives down on the two shutdown limits
    (hardware/robot_safety.py). ``enabled = False`` turns the decoder's
    checks off (finiteness and sizes are always checked).

    * ``angle_margin_deg``: joint angles may pass the joint ranges of
      :class:`Limits` (hip -40..120 deg, knee -120..0 deg, the X2's ranges)
      by this much before they are implausible: encoder calibration offset
      and the compliance of the mechanical end stops, 5 deg.
    * ``joint_speed_shutdown`` [rad/s]: the X2's own controller stack (CORC,
      ``config/x2_params.yaml`` ``max_velocity: 4.5``) disables the robot at
      a measured joint speed of 4.5 rad/s; the drives' hardware peak is
      3.2 rad/s (Section II-A), so a faster reading comes from a person
      back-driving the exo hard or from a faulty encoder. A reading at or
      beyond it is implausible to the decoder, and the robot side shuts
      down on it.
    * ``drive_torque_shutdown`` [Nm]: CORC disables the robot at a drive
      torque of 100 Nm (``max_torque: 100``; ``X2Robot::safetyCheck``
      tests the drives' reported torque, which a torque-controlled drive
      makes equal to its command). The robot side shuts down on a command
      asking that much.
    * ``joint_torque_max`` [Nm]: strain-gauge (link-side) readings beyond
      +-100 Nm are implausible. The drive produces at most 80 Nm
      (``limits.torque_max``) and friction about 5 Nm; the user's
      interaction in walking cannot load the transmission beyond what the
      drive resists, so only an end-stop impact or a sensor fault reads
      more, and neither says anything about the interaction torque the
      controllers estimate from the gauge.
    * ``joint_torque_rate_max`` [Nm/s]: the fastest change of the gauge
      reading. A full-scale command step (-80 -> +80 Nm) through the
      transmission (``drive.transmission_stiffness`` 3e4 Nm/rad,
      ``transmission_damping`` 237 Nm s/rad) against a locked link with the
      1.87 kg m^2 apparent rotor inertia changes the transmission torque by
      at most 59.5 Nm in 3 ms; a free link changes it less. So 2e4 Nm/s
      (60 Nm per 3 ms period): a faster change is an end-stop impact or a
      sensor fault. In the simulated walk (docs/results.md) every faster
      change is within 3 ticks of a knee end-stop contact.
    * ``pitch_max`` [rad]: beyond 1.2 rad (69 deg) of backpack pitch the
      person has fallen or the IMU is wrong.
    * ``pitch_rate_max`` [rad/s]: the backpack is braced to the trunk. A
      body toppling as a rigid rod from upright about its feet turns at
      sqrt(3 g / H (1 - cos 1.2)) = 3.3 rad/s (H = 1.74 m; 3.6 rad/s for
      H = 1.5 m) when it reaches ``pitch_max``; 4 rad/s allows for
      that and brace vibration. (A MEMS gyroscope's full scale,
      typically +-2000 deg/s = 35 rad/s, is far above and does not bind.)
    * GRF, force plates, for a person of up to 150 kg in the 22 kg exo
      (W = 172 kg x g = 1687 N): ``grf_vertical_max`` 3400 N = 2 W per foot
      (walking peaks at about 1.2 W), ``grf_vertical_min`` -50 N (load
      cells drift a little negative, never by more), and the horizontal
      force inside the friction cone, ``|Fx| <= grf_friction_max * max(Fz,
      0) + grf_margin`` with a friction coefficient of 1.0 (rubber soles on
      a treadmill belt, 0.6-1.0) and the 50 N load-cell margin: a shear
      force beyond it would make the foot slip. FSR insoles give no Fx,
      which is then neither used nor checked.
    """

    enabled: bool = True
    angle_margin_deg: float = 5.0
    joint_speed_shutdown: float = 4.5
    drive_torque_shutdown: float = 100.0
    joint_torque_max: float = 100.0
    joint_torque_rate_max: float = 2.0e4
    pitch_max: float = 1.2
    pitch_rate_max: float = 4.0
    grf_vertical_max: float = 3400.0
    grf_vertical_min: float = -50.0
    grf_friction_max: float = 1.0
    grf_margin: float = 50.0


@dc.dataclass
class Sensors:
    """Section II-A: strain-gauge resolution 0.3 Nm hip, 0.1 Nm knee."""

    torque_resolution_hip: float = 0.3
    torque_resolution_knee: float = 0.1


@dc.dataclass
class VirtualMass:
    """Table IV virtual masses [kg m^2] per generalised coordinate type."""

    backpack: float = 2.0
    thigh: float = 0.7
    shank: float = 0.5


@dc.dataclass
class HapticGains:
    """One row of Table V: k [Nm/rad], c [Nm s/rad], neutral q* [deg]."""

    k: float = 0.0
    c: float = 0.0
    q_star_deg: float = 0.0


@dc.dataclass
class Haptic:
    """Table V spring-dampers and the 5 Hz low-pass of Section IV-B."""

    hip_stance: HapticGains = dc.field(
        default_factory=lambda: HapticGains(50.0, 10.0, 25.0))
    hip_swing: HapticGains = dc.field(
        default_factory=lambda: HapticGains(30.0, 6.0, 25.0))
    knee_stance: HapticGains = dc.field(
        default_factory=lambda: HapticGains(30.0, 6.0, -45.0))
    knee_swing: HapticGains = dc.field(
        default_factory=lambda: HapticGains(25.0, 5.0, -45.0))
    filter_cutoff_hz: float = 5.0


@dc.dataclass
class Gait:
    """Fig. 2 state machine. ``f_lim_mode``: "ratio" (F_lim = f_lim_ratio x
    total vertical force) or "absolute" (F_lim = f_lim_absolute [N]).
    Below ``flight_force`` [N] total vertical force the state is flight.
    States may change at most once every ``debounce`` [s] (150 ms, Fig. 2)."""

    f_lim_mode: str = "ratio"
    f_lim_ratio: float = 0.1
    f_lim_absolute: float = 50.0
    flight_force: float = 20.0
    debounce: float = 0.150
    use_horizontal_grf: bool = True  # False: insole/FSR mode, gamma = 0


@dc.dataclass
class Conditioning:
    """Low-pass of the measured part of the interaction-torque estimate,
    slower along the double-stance co-contraction pattern (not in the
    paper; both controllers, exo_drake/control/blocks/estimate_conditioning.py and
    docs/architecture.md "Closed-loop stability"). ``cutoff_hz``: first
    order, 10 Hz -- the per-tick torque-feedback map of eqs. 15-24 with
    the Table IV virtual masses has gains down to -5.7 (single stance) and
    -9.5 (double stance; rotor inertia included), stable through the filter
    for gains above -(1 + a)/(1 - a) = -10.6 at 10 Hz (a = exp(-2 pi f_c
    dt)); in the simulated walk the chatter set in at 20 Hz. 0 disables
    the filter.
    ``cocontraction_cutoff_hz``: WECC, double stance: the component of the
    residual along the co-contraction torque pattern (the 1-D null space of
    Section II-B, a blocked mode with per-tick gain down to -9.5) gets its
    own, slower first-order low-pass, 2 Hz (stable for gains above -52);
    0 removes the component, a value >= ``cutoff_hz`` turns this off."""

    cutoff_hz: float = 10.0
    cocontraction_cutoff_hz: float = 2.0
    # Within this margin of a joint's mechanical stop (``limits``) the
    # measured residuals of that leg's hip and knee are replaced by zero:
    # the stop's impact reaches both gauges of the leg (the knee's directly,
    # the hip's through the thigh) and eqs. 15-19 cannot tell it from an
    # interaction torque (Section VII names the explicit modelling of joint
    # limits as future work). 0.3 deg covers the engaged stop (the simulated
    # knee stop engages with 0.1-0.4 deg of penetration); 0 disables it.
    joint_stop_margin_deg: float = 0.3


@dc.dataclass
class ExoParams:
    """All parameters of the exoskeleton and its controllers."""

    inertials: Inertials = dc.field(default_factory=Inertials)
    geometry: Geometry = dc.field(default_factory=Geometry)
    drive: Drive = dc.field(default_factory=Drive)
    limits: Limits = dc.field(default_factory=Limits)
    sensors: Sensors = dc.field(default_factory=Sensors)
    plausibility: Plausibility = dc.field(default_factory=Plausibility)
    control_period: float = 0.003  # s, 333 Hz (Section II-A)
    virtual_mass_single: VirtualMass = dc.field(default_factory=VirtualMass)
    virtual_mass_double: VirtualMass = dc.field(
        default_factory=lambda: VirtualMass(3.5, 1.2, 0.87))
    haptic: Haptic = dc.field(default_factory=Haptic)
    gait: Gait = dc.field(default_factory=Gait)
    conditioning: Conditioning = dc.field(default_factory=Conditioning)

    @property
    def exo_mass(self) -> float:
        i = self.inertials
        legs = (i.upper_thigh.mass + i.lower_thigh.mass + i.upper_shank.mass
                + i.lower_shank.mass + i.foot.mass)
        return i.backpack.mass + 2.0 * legs

    def with_link_lengths(self, *, thigh: float, shank: float) -> "ExoParams":
        """Subject fit (Section IV): a copy with new thigh/shank lengths."""
        new = dc.replace(self, geometry=dc.replace(
            self.geometry, thigh_length=thigh, shank_length=shank))
        validate(new)
        return new


def _check(cond: bool, field: str, msg: str) -> None:
    if not cond:
        raise ParamError(f"{field}: {msg}")


def _finite(x: float) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(x)


# The parameters :func:`validated_once` has checked, while its block runs.
_CHECKED: contextvars.ContextVar = contextvars.ContextVar(
    "exo_drake_checked_params", default=None)


@contextlib.contextmanager
def validated_once(p: ExoParams):
    """Validate ``p`` once; inside the block :func:`validate` of this very
    object returns at once. Every block of ``control/`` checks the params
    it is built with; a factory that builds many of them
    (:func:`exo_drake.control.factory.make_controller`) checks them once."""
    validate(p)
    token = _CHECKED.set(p)
    try:
        yield p
    finally:
        _CHECKED.reset(token)


def validate(p: ExoParams) -> ExoParams:
    """Raise :class:`ParamError` naming the first field out of range
    (at once for the params of a running :func:`validated_once`)."""
    if p is _CHECKED.get():
        return p
    return _validate(p)


def _validate(p: ExoParams) -> ExoParams:
    for name in ("upper_thigh", "lower_thigh", "upper_shank", "lower_shank",
                 "foot"):
        link: LinkMass = getattr(p.inertials, name)
        f = f"inertials.{name}"
        _check(_finite(link.mass) and link.mass > 0, f + ".mass",
               f"must be a finite mass > 0 kg, got {link.mass}")
        _check(_finite(link.inertia) and link.inertia > 0, f + ".inertia",
               f"must be a finite inertia > 0 kg m^2, got {link.inertia}")
        _check(_finite(link.com_offset) and 0 <= link.com_offset <= 0.5,
               f + ".com_offset", f"must be in [0, 0.5] m, got {link.com_offset}")
    bp = p.inertials.backpack
    _check(_finite(bp.mass) and bp.mass > 0, "inertials.backpack.mass",
           f"must be a finite mass > 0 kg, got {bp.mass}")
    _check(_finite(bp.inertia) and bp.inertia > 0, "inertials.backpack.inertia",
           f"must be a finite inertia > 0 kg m^2, got {bp.inertia}")
    for fld in ("com_up", "com_forward"):
        v = getattr(bp, fld)
        _check(_finite(v) and abs(v) <= 1.0, f"inertials.backpack.{fld}",
               f"must be in [-1, 1] m, got {v}")
    g = p.geometry
    for fld in ("thigh_length", "shank_length"):
        v = getattr(g, fld)
        _check(_finite(v) and 0.3 <= v <= 0.5, f"geometry.{fld}",
               f"must be in [0.3, 0.5] m, got {v}")
    i = p.inertials
    _check(i.upper_thigh.com_offset + i.lower_thigh.com_offset
           <= g.thigh_length, "inertials.lower_thigh.com_offset",
           "thigh CoM offsets exceed the thigh length")
    _check(i.upper_shank.com_offset + i.lower_shank.com_offset
           <= g.shank_length, "inertials.lower_shank.com_offset",
           "shank CoM offsets exceed the shank length")
    for fld in ("hip_width", "ankle_height", "heel_back", "toe_forward"):
        v = getattr(g, fld)
        _check(_finite(v) and 0 < v <= 0.6, f"geometry.{fld}",
               f"must be in (0, 0.6] m, got {v}")
    _check(_finite(g.footplate_thickness)
           and 0.002 <= g.footplate_thickness < 0.5 * g.ankle_height,
           "geometry.footplate_thickness",
           f"must be in [0.002, ankle_height/2) m, got {g.footplate_thickness}")
    d = p.drive
    _check(_finite(d.gear_ratio) and d.gear_ratio >= 1, "drive.gear_ratio",
           f"must be >= 1, got {d.gear_ratio}")
    _check(_finite(d.rotor_inertia) and d.rotor_inertia >= 0,
           "drive.rotor_inertia", f"must be >= 0 kg m^2, got {d.rotor_inertia}")
    for fld in ("coulomb", "viscous"):
        v = getattr(d, fld)
        _check(len(v) == 4, f"drive.{fld}",
               f"must have 4 entries [LH, LK, RH, RK], got {len(v)}")
        _check(all(_finite(x) and 0 <= x <= 50 for x in v), f"drive.{fld}",
               f"entries must be in [0, 50], got {v}")
    _check(_finite(d.sign_band) and 0 < d.sign_band <= 1, "drive.sign_band",
           f"must be in (0, 1] rad/s, got {d.sign_band}")
    _check(_finite(d.transmission_stiffness)
           and 1e3 <= d.transmission_stiffness <= 1e7,
           "drive.transmission_stiffness",
           f"must be in [1e3, 1e7] Nm/rad, got {d.transmission_stiffness}")
    _check(_finite(d.transmission_damping)
           and 0 <= d.transmission_damping <= 1e4,
           "drive.transmission_damping",
           f"must be in [0, 1e4] Nm s/rad, got {d.transmission_damping}")
    lim = p.limits
    for fld in ("torque_max", "power_max", "velocity_max", "velocity_peak"):
        v = getattr(lim, fld)
        _check(_finite(v) and v > 0, f"limits.{fld}", f"must be > 0, got {v}")
    _check(lim.velocity_max <= lim.velocity_peak, "limits.velocity_max",
           f"must not exceed limits.velocity_peak ({lim.velocity_peak})")
    _check(lim.hip_min_deg < lim.hip_max_deg, "limits.hip_min_deg",
           "must be below limits.hip_max_deg")
    _check(lim.knee_min_deg < lim.knee_max_deg <= 0.0, "limits.knee_max_deg",
           "knee range must satisfy knee_min_deg < knee_max_deg <= 0")
    s = p.sensors
    for fld in ("torque_resolution_hip", "torque_resolution_knee"):
        v = getattr(s, fld)
        _check(_finite(v) and 0 <= v <= 5, f"sensors.{fld}",
               f"must be in [0, 5] Nm, got {v}")
    _validate_plausibility(p)
    _check(_finite(p.control_period) and 1e-4 <= p.control_period <= 0.05,
           "control_period", f"must be in [1e-4, 0.05] s, got {p.control_period}")
    for grp in ("virtual_mass_single", "virtual_mass_double"):
        vm = getattr(p, grp)
        for fld in ("backpack", "thigh", "shank"):
            v = getattr(vm, fld)
            _check(_finite(v) and 0 < v <= 100, f"{grp}.{fld}",
                   f"must be in (0, 100] kg m^2, got {v}")
    h = p.haptic
    for row in ("hip_stance", "hip_swing", "knee_stance", "knee_swing"):
        gains = getattr(h, row)
        _check(_finite(gains.k) and gains.k >= 0, f"haptic.{row}.k",
               f"must be >= 0 Nm/rad, got {gains.k}")
        _check(_finite(gains.c) and gains.c >= 0, f"haptic.{row}.c",
               f"must be >= 0 Nm s/rad, got {gains.c}")
        _check(_finite(gains.q_star_deg) and abs(gains.q_star_deg) <= 180,
               f"haptic.{row}.q_star_deg", "must be in [-180, 180] deg")
    _check(_finite(h.filter_cutoff_hz) and 0 < h.filter_cutoff_hz
           < 0.5 / p.control_period, "haptic.filter_cutoff_hz",
           f"must be in (0, Nyquist={0.5 / p.control_period:g}) Hz")
    gt = p.gait
    _check(gt.f_lim_mode in ("ratio", "absolute"), "gait.f_lim_mode",
           f"must be 'ratio' or 'absolute', got {gt.f_lim_mode!r}")
    _check(_finite(gt.f_lim_ratio) and 0 <= gt.f_lim_ratio < 0.5,
           "gait.f_lim_ratio", f"must be in [0, 0.5), got {gt.f_lim_ratio}")
    _check(_finite(gt.f_lim_absolute) and gt.f_lim_absolute >= 0,
           "gait.f_lim_absolute", f"must be >= 0 N, got {gt.f_lim_absolute}")
    _check(_finite(gt.flight_force) and gt.flight_force >= 0,
           "gait.flight_force", f"must be >= 0 N, got {gt.flight_force}")
    _check(_finite(gt.debounce) and 0 <= gt.debounce <= 2.0, "gait.debounce",
           f"must be in [0, 2] s, got {gt.debounce}")
    cd = p.conditioning
    _check(_finite(cd.cutoff_hz) and 0 <= cd.cutoff_hz
           < 0.5 / p.control_period, "conditioning.cutoff_hz",
           f"must be in [0, Nyquist={0.5 / p.control_period:g}) Hz (0 = off),"
           f" got {cd.cutoff_hz}")
    _check(_finite(cd.cocontraction_cutoff_hz) and 0 <= cd.cocontraction_cutoff_hz
           < 0.5 / p.control_period, "conditioning.cocontraction_cutoff_hz",
           f"must be in [0, Nyquist={0.5 / p.control_period:g}) Hz (0 = removed),"
           f" got {cd.cocontraction_cutoff_hz}")
    _check(_finite(cd.joint_stop_margin_deg)
           and 0 <= cd.joint_stop_margin_deg <= 10,
           "conditioning.joint_stop_margin_deg",
           f"must be in [0, 10] deg (0 = off), got {cd.joint_stop_margin_deg}")
    return p


def _validate_plausibility(p: ExoParams) -> None:
    pl = p.plausibility
    f = "plausibility."
    _check(isinstance(pl.enabled, bool), f + "enabled",
           f"must be true or false, got {pl.enabled!r}")
    _check(_finite(pl.angle_margin_deg) and 0 <= pl.angle_margin_deg <= 30,
           f + "angle_margin_deg",
           f"must be in [0, 30] deg, got {pl.angle_margin_deg}")
    _check(_finite(pl.joint_speed_shutdown)
           and p.limits.velocity_peak <= pl.joint_speed_shutdown <= 20,
           f + "joint_speed_shutdown",
           f"must be in [limits.velocity_peak={p.limits.velocity_peak:g}, 20] "
           f"rad/s, got {pl.joint_speed_shutdown}")
    _check(_finite(pl.drive_torque_shutdown)
           and p.limits.torque_max < pl.drive_torque_shutdown <= 1000,
           f + "drive_torque_shutdown",
           f"must be in (limits.torque_max={p.limits.torque_max:g}, 1000] Nm, "
           f"got {pl.drive_torque_shutdown}")
    _check(_finite(pl.joint_torque_max)
           and p.limits.torque_max <= pl.joint_torque_max <= 10000,
           f + "joint_torque_max",
           f"must be in [limits.torque_max={p.limits.torque_max:g}, 10000] Nm, "
           f"got {pl.joint_torque_max}")
    _check(_finite(pl.joint_torque_rate_max)
           and 1e2 <= pl.joint_torque_rate_max <= 1e7,
           f + "joint_torque_rate_max",
           f"must be in [1e2, 1e7] Nm/s, got {pl.joint_torque_rate_max}")
    _check(_finite(pl.pitch_max) and 0.1 <= pl.pitch_max <= math.pi / 2,
           f + "pitch_max", f"must be in [0.1, pi/2] rad, got {pl.pitch_max}")
    _check(_finite(pl.pitch_rate_max) and 0.1 <= pl.pitch_rate_max <= 50,
           f + "pitch_rate_max",
           f"must be in [0.1, 50] rad/s, got {pl.pitch_rate_max}")
    _check(_finite(pl.grf_vertical_max) and 100 <= pl.grf_vertical_max <= 1e5,
           f + "grf_vertical_max",
           f"must be in [100, 1e5] N, got {pl.grf_vertical_max}")
    _check(_finite(pl.grf_vertical_min) and -1000 <= pl.grf_vertical_min <= 0,
           f + "grf_vertical_min",
           f"must be in [-1000, 0] N, got {pl.grf_vertical_min}")
    _check(_finite(pl.grf_friction_max) and 0.1 <= pl.grf_friction_max <= 10,
           f + "grf_friction_max",
           f"must be in [0.1, 10], got {pl.grf_friction_max}")
    _check(_finite(pl.grf_margin) and 0 <= pl.grf_margin <= 1000,
           f + "grf_margin", f"must be in [0, 1000] N, got {pl.grf_margin}")


def _leaves(node, path=()):
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _leaves(v, (*path, str(k)))
    else:
        yield path, node


def yaml_error_message(schema, text: str, defaults, exc: Exception) -> str:
    """One line saying why ``yaml_load_typed(schema, text)`` failed with
    ``exc``: the line and column of a YAML syntax error, or the field whose
    value cannot be read as its type (each field of ``text`` is loaded on
    its own, with Drake's own loader, to find it)."""
    if isinstance(exc, yaml.YAMLError):
        mark = getattr(exc, "problem_mark", None)
        where = (f" at line {mark.line + 1}, column {mark.column + 1}"
                 if mark is not None else "")
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        return f"YAML syntax error{where}: {problem}"
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError:
        data = None
    for path, value in _leaves(data if isinstance(data, dict) else {}):
        node = value
        for k in reversed(path):
            node = {k: node}
        try:
            yaml_load_typed(schema=schema, data=yaml.safe_dump(node),
                            defaults=defaults)
        except Exception as e:
            msg = str(e).splitlines()[0] if str(e) else type(e).__name__
            if "unknown to the schema" in msg:
                return f"{'.'.join(path)}: unknown field"
            return f"{'.'.join(path)}: cannot read {value!r} ({msg})"
    return str(exc).splitlines()[0] if str(exc) else type(exc).__name__


def load_typed_yaml(schema, *, path: Path | None = None, text: str | None = None,
                    defaults):
    """``yaml_load_typed`` of a file or a YAML string; any failure (unknown
    key, wrong type, YAML syntax, unreadable file) raises ``ValueError``
    with one line naming the field (:func:`yaml_error_message`)."""
    try:
        if path is not None:
            text = Path(path).read_text()
        return yaml_load_typed(schema=schema, data=text, defaults=defaults)
    except OSError as e:
        raise ValueError(f"cannot read ({e.strerror or e})") from e
    except (RuntimeError, ValueError, TypeError, yaml.YAMLError) as e:
        raise ValueError(yaml_error_message(schema, text or "", defaults, e)) \
            from e


def load_params(path: str | Path | None = None) -> ExoParams:
    """Load parameters from YAML; ``None`` returns the validated defaults.

    Keys missing from the file keep their defaults; unknown keys, values of
    the wrong type, YAML syntax errors, a missing file and out-of-range
    values raise :class:`ParamError` naming the file and the field.
    """
    if path is None:
        return validate(ExoParams())
    path = Path(path)
    if not path.is_file():
        raise ParamError(f"params file: {path} does not exist")
    try:
        p = load_typed_yaml(ExoParams, path=path, defaults=ExoParams())
    except ValueError as e:
        raise ParamError(f"params file {path}: {e}") from e
    return validate(p)
