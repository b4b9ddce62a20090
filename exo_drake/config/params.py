"""Exoskeleton and controller parameters as dataclasses loaded from YAML.

Every default cites its source; ``models/x2_params.yaml`` repeats them with
the same citations. Load with :func:`load_params`, which uses Drake's
``yaml_load_typed`` (unknown keys are an error) and then checks the ranges
of :data:`PARAMS_TABLE` once, raising :class:`ParamError` that names the
offending field.

Joint order everywhere: left hip, left knee, right hip, right knee.
"""


import dataclasses as dc
import math
from pathlib import Path
from typing import List

from exo_drake.config import checker
from exo_drake.config.checker import (BOOL, Table, derived, number, one_of,
                                      ref, rule, vector)
from exo_drake.config.yaml_io import load_typed_yaml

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


# -- the ranges of every field (the one checker, exo_drake.config.checker) ------
_LINKS = ("upper_thigh", "lower_thigh", "upper_shank", "lower_shank", "foot")
_NYQUIST = derived(lambda p: 0.5 / p.control_period, "Nyquist")
PARAMS_TABLE: Table = (
    *((f"inertials.{name}.{f}", spec) for name in _LINKS for f, spec in (
        ("mass", number(0, lo_open=True, unit=" kg")),
        ("inertia", number(0, lo_open=True, unit=" kg m^2")),
        ("com_offset", number(0, 0.5, unit=" m")))),
    ("inertials.backpack.mass", number(0, lo_open=True, unit=" kg")),
    ("inertials.backpack.inertia", number(0, lo_open=True, unit=" kg m^2")),
    ("inertials.backpack.com_up", number(-1, 1, unit=" m")),
    ("inertials.backpack.com_forward", number(-1, 1, unit=" m")),
    ("geometry.thigh_length", number(0.3, 0.5, unit=" m")),
    ("geometry.shank_length", number(0.3, 0.5, unit=" m")),
    ("inertials.lower_thigh.com_offset", rule(
        lambda x, p: p.inertials.upper_thigh.com_offset + x
        <= p.geometry.thigh_length, "thigh CoM offsets exceed the thigh length")),
    ("inertials.lower_shank.com_offset", rule(
        lambda x, p: p.inertials.upper_shank.com_offset + x
        <= p.geometry.shank_length, "shank CoM offsets exceed the shank length")),
    *((f"geometry.{f}", number(0, 0.6, lo_open=True, unit=" m"))
      for f in ("hip_width", "ankle_height", "heel_back", "toe_forward")),
    ("geometry.footplate_thickness", number(
        0.002, derived(lambda p: 0.5 * p.geometry.ankle_height, "ankle_height/2"),
        hi_open=True, unit=" m")),
    ("drive.gear_ratio", number(1)),
    ("drive.rotor_inertia", number(0, unit=" kg m^2")),
    ("drive.coulomb", vector(4, number(0, 50), names="[LH, LK, RH, RK]")),
    ("drive.viscous", vector(4, number(0, 50), names="[LH, LK, RH, RK]")),
    ("drive.sign_band", number(0, 1, lo_open=True, unit=" rad/s")),
    ("drive.transmission_stiffness",
     number((1e3, "1e3"), (1e7, "1e7"), unit=" Nm/rad")),
    ("drive.transmission_damping", number(0, (1e4, "1e4"), unit=" Nm s/rad")),
    *((f"limits.{f}", number(0, lo_open=True))
      for f in ("torque_max", "power_max", "velocity_max", "velocity_peak")),
    ("limits.velocity_max", number(hi=ref("limits.velocity_peak"))),
    ("limits.hip_min_deg", rule(lambda x, p: x < p.limits.hip_max_deg,
                                "must be below limits.hip_max_deg")),
    ("limits.knee_max_deg", rule(
        lambda x, p: p.limits.knee_min_deg < x <= 0.0,
        "knee range must satisfy knee_min_deg < knee_max_deg <= 0")),
    ("sensors.torque_resolution_hip", number(0, 5, unit=" Nm")),
    ("sensors.torque_resolution_knee", number(0, 5, unit=" Nm")),
    ("plausibility.enabled", BOOL),
    ("plausibility.angle_margin_deg", number(0, 30, unit=" deg")),
    ("plausibility.joint_speed_shutdown",
     number(ref("limits.velocity_peak"), 20, unit=" rad/s")),
    ("plausibility.drive_torque_shutdown",
     number(ref("limits.torque_max"), 1000, lo_open=True, unit=" Nm")),
    ("plausibility.joint_torque_max",
     number(ref("limits.torque_max"), 10000, unit=" Nm")),
    ("plausibility.joint_torque_rate_max",
     number((1e2, "1e2"), (1e7, "1e7"), unit=" Nm/s")),
    ("plausibility.pitch_max", number(0.1, (math.pi / 2, "pi/2"), unit=" rad")),
    ("plausibility.pitch_rate_max", number(0.1, 50, unit=" rad/s")),
    ("plausibility.grf_vertical_max", number(100, (1e5, "1e5"), unit=" N")),
    ("plausibility.grf_vertical_min", number(-1000, 0, unit=" N")),
    ("plausibility.grf_friction_max", number(0.1, 10)),
    ("plausibility.grf_margin", number(0, 1000, unit=" N")),
    ("control_period", number((1e-4, "1e-4"), 0.05, unit=" s")),
    *((f"{group}.{f}", number(0, 100, lo_open=True, unit=" kg m^2"))
      for group in ("virtual_mass_single", "virtual_mass_double")
      for f in ("backpack", "thigh", "shank")),
    *((f"haptic.{row}.{f}", spec)
      for row in ("hip_stance", "hip_swing", "knee_stance", "knee_swing")
      for f, spec in (("k", number(0, unit=" Nm/rad")),
                      ("c", number(0, unit=" Nm s/rad")),
                      ("q_star_deg", number(-180, 180, unit=" deg")))),
    ("haptic.filter_cutoff_hz",
     number(0, _NYQUIST, lo_open=True, hi_open=True, unit=" Hz")),
    ("gait.f_lim_mode", one_of("ratio", "absolute")),
    ("gait.f_lim_ratio", number(0, 0.5, hi_open=True)),
    ("gait.f_lim_absolute", number(0, unit=" N")),
    ("gait.flight_force", number(0, unit=" N")),
    ("gait.debounce", number(0, 2, unit=" s")),
    ("gait.use_horizontal_grf", BOOL),
    ("conditioning.cutoff_hz",
     number(0, _NYQUIST, hi_open=True, unit=" Hz (0 = off)")),
    ("conditioning.cocontraction_cutoff_hz",
     number(0, _NYQUIST, hi_open=True, unit=" Hz (0 = removed)")),
    ("conditioning.joint_stop_margin_deg",
     number(0, 10, unit=" deg (0 = off)")),
)


def validate(p: ExoParams) -> ExoParams:
    """``p``, or :class:`ParamError` naming the first field out of range
    (:data:`PARAMS_TABLE`). Called where parameters are made: loaded
    (:func:`load_params`) or derived (a subject's fit); the blocks built
    from them do not check them again."""
    return checker.check(p, PARAMS_TABLE, ParamError)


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
