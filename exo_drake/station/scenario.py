"""Scenario of a simulated trial, in the style of Drake's
``examples/hardware_sim``: a dataclass tree loaded with ``yaml_load_typed``
from a file, then ``--set key=value`` overrides applied as YAML snippets on
top (each override is ``dotted.key=<YAML value>``).

    s = load_scenario("models/scenarios/default.yaml",
                      ["subject=light", "drive=no-drive", "sensors.torque_noise_std=0.2"])

``subject=NAME`` picks one of the subjects in ``models/subjects.yaml``.
:func:`validate_scenario` raises :class:`ScenarioError` naming the field and
its allowed range. :func:`scenario_to_yaml` writes the resolved scenario
(every field) so a run folder can reproduce the trial.

(No ``from __future__ import annotations`` here: ``yaml_load_typed`` reads
the dataclass field types, which must be real types, not strings.)
"""

import dataclasses as dc
import math
from pathlib import Path
from typing import Sequence

import yaml
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

from exo_drake.params import MODELS_DIR

SCENARIO_DIR = MODELS_DIR / "scenarios"
DEFAULT_SCENARIO_FILE = SCENARIO_DIR / "default.yaml"
SUBJECTS_FILE = MODELS_DIR / "subjects.yaml"

CONTROLLERS = ("wecc", "simplified", "none")
DRIVE_MODELS = ("compliant", "rigid")
MODES = ("transparent", "haptic")
DRIVES = ("on", "no-drive")
GRF_MODES = ("force_plate", "insole")
MOTIONS = ("walk", "stand", "stand_left")
MAX_DURATION = 3600.0   # s, the longest trial (person_reference.py builds for it)


class ScenarioError(ValueError):
    """A scenario field is unknown, of the wrong type or out of range."""


@dc.dataclass
class Subject:
    """A participant (Section IV cohort: 71.6 +- 12.9 kg, 174 +- 1.7 cm).

    ``thigh_length``/``shank_length`` are the exo's link lengths fitted to
    the subject (= the person's hip-knee and knee-ankle distances,
    Drillis & Contini 0.245 H and 0.246 H; see station/anthropometry.py).
    """

    name: str = "mean"
    body_mass: float = 71.6
    height: float = 1.74
    thigh_length: float = 0.426
    shank_length: float = 0.428


@dc.dataclass
class SensorOptions:
    """Measurement models (station/sensors.py). Noise is Gaussian, seeded by
    ``Scenario.seed``; zero means noiseless."""

    torque_noise_std: float = 0.0     # Nm, strain gauges, before quantisation
    torque_quantise: bool = True      # 0.3 Nm hip / 0.1 Nm knee (Section II-A)
    imu_pitch_noise_std: float = 0.0  # rad
    imu_rate_noise_std: float = 0.0   # rad/s
    imu_pitch_bias: float = 0.0       # rad
    imu_rate_bias: float = 0.0        # rad/s
    grf_mode: str = "force_plate"     # "force_plate" [Fx, Fz] | "insole" [0, Fz]
    grf_noise_std: float = 0.0        # N


@dc.dataclass
class Cuff:
    """One strap as a LinearBushingRollPitchYaw: isotropic translational
    stiffness [N/m] / damping [N s/m], torsional (sagittal) stiffness
    [N m/rad] / damping [N m s/rad], and its place on the segment (meaning
    per cuff, see :class:`Cuffs`)."""

    stiffness: float = 5000.0
    damping: float = 100.0
    torsional_stiffness: float = 5.0
    torsional_damping: float = 0.1
    position: float = 0.5


@dc.dataclass
class Cuffs:
    """Person-exo straps. Translational stiffness of the order of the
    2.1-4.5 N/mm measured for an exoskeleton cuff interface by Schiebl et
    al., Sensors 25:4605 (2025). The trunk brace (the backpack's hip belt
    and shoulder straps) is wider and stiffer, 20 N/mm; in pitch it acts as
    two such bands 0.4 m apart, 2 x 20 N/mm x (0.2 m)^2 = 1600 N m/rad. The
    foot strap binds the shoe into the footplate, 10 N/mm (shoe upper and
    sole, no soft tissue). Damping: tissue time constant 0.02 s
    (k x 0.02 s) for every cuff. Positions: trunk_brace [m above the hip
    axis], thigh [fraction of the thigh below the hip], shank [fraction of
    the shank below the knee], foot_strap [m ahead of the ankle, at half
    the ankle height]. (docs/architecture.md, "Simulation station": with a
    300 N m/rad brace the backpack pitched +-10 deg against the trunk.)"""

    trunk_brace: Cuff = dc.field(default_factory=lambda: Cuff(
        20000.0, 400.0, 1600.0, 32.0, 0.20))
    thigh: Cuff = dc.field(default_factory=lambda: Cuff(
        5000.0, 100.0, 5.0, 0.1, 0.5))
    shank: Cuff = dc.field(default_factory=lambda: Cuff(
        5000.0, 100.0, 5.0, 0.1, 0.5))
    foot_strap: Cuff = dc.field(default_factory=lambda: Cuff(
        10000.0, 200.0, 100.0, 2.0, 0.05))


@dc.dataclass
class PersonOptions:
    """The simulated person (station/person.py). Joint impedance per kg of
    body mass; the pelvis follows the prescribed treadmill trajectory
    through stiff "hand-rail" springs; ``rail_weight_support`` is the
    fraction of body weight the feed-forward leaves to the rails."""

    motion: str = "walk"                 # "walk" | "stand" | "stand_left"
    joint_stiffness: float = 6.0         # N m/(rad kg), hips, knees, ankles
    joint_damping: float = 0.3           # N m s/(rad kg)
    rail_stiffness: float = 5.0e4        # N/m, pelvis x and z
    rail_damping: float = 5.0e3          # N s/m
    trunk_stiffness: float = 5.0e3       # N m/rad, trunk pitch
    trunk_damping: float = 5.0e2         # N m s/rad
    rail_weight_support: float = 0.1
    gait_file: str = ""                  # "" = models/gait_reference.yaml


@dc.dataclass
class ContactOptions:
    """Point contacts (SAP). The footplates' heel and toe spheres on the
    treadmill belt (``friction``, ``stiffness``, ``relaxation_time``); the
    person's shoe soles (heel and ball spheres) on the footplates' top
    (``sole_*``): the shoe's midsole and the heel pad in series, the
    compliant part of that contact (the plate itself is 100x stiffer).
    ``sole_stiffness`` 1e5 N/m per point: a standing person's half body
    weight on each shoe compresses each of its two points by about 2 mm,
    the order of a walking shoe's midsole and heel pad under body weight
    (a stated estimate); rubber on aluminium tread friction 0.8."""

    friction: float = 0.8          # static = dynamic Coulomb coefficient
    stiffness: float = 2.0e5       # N/m per contact point
    relaxation_time: float = 0.01  # s, SAP linear dissipation
    sole_friction: float = 0.8
    sole_stiffness: float = 1.0e5      # N/m per contact point
    sole_relaxation_time: float = 0.01  # s


@dc.dataclass
class Scenario:
    """One simulated trial (Section IV: treadmill 1.1 km/h, 40 bpm)."""

    subject: Subject = dc.field(default_factory=Subject)
    controller: str = "wecc"        # "wecc" | "simplified" | "none"
    mode: str = "transparent"       # "transparent" | "haptic"
    drive: str = "on"               # "on" | "no-drive"
    drive_model: str = "compliant"  # "compliant" (two-mass) | "rigid"
    speed_kmh: float = 1.1
    step_time: float = 1.5          # s between heel strikes (40 bpm)
    duration: float = 10.0          # s
    time_step: float = 0.0015       # s, discrete plant (the convergence test
                                    # picks it: tests/test_time_step.py)
    seed: int = 0
    sensors: SensorOptions = dc.field(default_factory=SensorOptions)
    cuffs: Cuffs = dc.field(default_factory=Cuffs)
    person: PersonOptions = dc.field(default_factory=PersonOptions)
    contact: ContactOptions = dc.field(default_factory=ContactOptions)
    params_file: str = ""           # exo parameters; "" = models/x2_params.yaml
    visualize: bool = False         # Meshcat
    record_html: str = ""           # save a Meshcat replay here ("" = none)

    @property
    def speed(self) -> float:
        """Treadmill speed [m/s]."""
        return self.speed_kmh / 3.6


def _check(ok: bool, field: str, msg: str) -> None:
    if not ok:
        raise ScenarioError(f"{field}: {msg}")


def _finite(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) \
        and math.isfinite(x)


def _in(x, lo, hi, field, unit="", open_lo=False):
    ok = _finite(x) and (x > lo if open_lo else x >= lo) and x <= hi
    br = "(" if open_lo else "["
    _check(ok, field, f"must be in {br}{lo:g}, {hi:g}]{unit}, got {x!r}")


def _one_of(x, allowed, field):
    _check(x in allowed, field, f"must be one of {list(allowed)}, got {x!r}")


def validate_scenario(s: Scenario, *, control_period: float = 0.003) -> Scenario:
    """Raise :class:`ScenarioError` naming the first field out of range.

    ``time_step`` must divide the controller period (sensors are sampled
    every ``control_period``; 1 ms, 0.75 ms, 1.5 ms, 3 ms all do for 3 ms).
    """
    sub = s.subject
    _check(isinstance(sub.name, str) and sub.name != "", "subject.name",
           "must be a non-empty string")
    _in(sub.body_mass, 30.0, 150.0, "subject.body_mass", " kg")
    _in(sub.height, 1.40, 2.10, "subject.height", " m")
    _in(sub.thigh_length, 0.30, 0.50, "subject.thigh_length",
        " m (exo adjustment range)")
    _in(sub.shank_length, 0.30, 0.50, "subject.shank_length",
        " m (exo adjustment range)")
    _one_of(s.controller, CONTROLLERS, "controller")
    _one_of(s.mode, MODES, "mode")
    _one_of(s.drive, DRIVES, "drive")
    _one_of(s.drive_model, DRIVE_MODELS, "drive_model")
    _in(s.speed_kmh, 0.0, 4.0, "speed_kmh", " km/h", open_lo=True)
    _in(s.step_time, 0.5, 3.0, "step_time", " s")
    _in(s.duration, 0.0, MAX_DURATION, "duration", " s", open_lo=True)
    _in(s.time_step, 1e-4, 5e-3, "time_step", " s")
    ratio = control_period / s.time_step
    _check(abs(ratio - round(ratio)) < 1e-6, "time_step",
           f"must divide the control period {control_period:g} s "
           f"(e.g. 0.001, 0.0015), got {s.time_step:g}")
    _check(isinstance(s.seed, int) and not isinstance(s.seed, bool)
           and 0 <= s.seed < 2 ** 32, "seed", "must be an integer in [0, 2^32)")
    se = s.sensors
    _in(se.torque_noise_std, 0.0, 10.0, "sensors.torque_noise_std", " Nm")
    _in(se.imu_pitch_noise_std, 0.0, 0.5, "sensors.imu_pitch_noise_std", " rad")
    _in(se.imu_rate_noise_std, 0.0, 5.0, "sensors.imu_rate_noise_std", " rad/s")
    _in(se.imu_pitch_bias, -0.5, 0.5, "sensors.imu_pitch_bias", " rad")
    _in(se.imu_rate_bias, -1.0, 1.0, "sensors.imu_rate_bias", " rad/s")
    _one_of(se.grf_mode, GRF_MODES, "sensors.grf_mode")
    _in(se.grf_noise_std, 0.0, 200.0, "sensors.grf_noise_std", " N")
    positions = {"trunk_brace": (0.0, 0.5), "thigh": (0.05, 0.95),
                 "shank": (0.05, 0.95), "foot_strap": (-0.05, 0.15)}
    for name, (lo, hi) in positions.items():
        c: Cuff = getattr(s.cuffs, name)
        f = f"cuffs.{name}"
        _in(c.stiffness, 0.0, 1e6, f + ".stiffness", " N/m", open_lo=True)
        _in(c.damping, 0.0, 1e5, f + ".damping", " N s/m")
        _in(c.torsional_stiffness, 0.0, 1e5, f + ".torsional_stiffness",
            " N m/rad")
        _in(c.torsional_damping, 0.0, 1e4, f + ".torsional_damping",
            " N m s/rad")
        _in(c.position, lo, hi, f + ".position")
    p = s.person
    _one_of(p.motion, MOTIONS, "person.motion")
    _in(p.joint_stiffness, 0.0, 100.0, "person.joint_stiffness",
        " N m/(rad kg)", open_lo=True)
    _in(p.joint_damping, 0.0, 10.0, "person.joint_damping", " N m s/(rad kg)")
    _in(p.rail_stiffness, 0.0, 1e7, "person.rail_stiffness", " N/m", open_lo=True)
    _in(p.rail_damping, 0.0, 1e6, "person.rail_damping", " N s/m")
    _in(p.trunk_stiffness, 0.0, 1e6, "person.trunk_stiffness", " N m/rad",
        open_lo=True)
    _in(p.trunk_damping, 0.0, 1e5, "person.trunk_damping", " N m s/rad")
    _in(p.rail_weight_support, 0.0, 1.0, "person.rail_weight_support")
    _check(p.gait_file == "" or Path(p.gait_file).is_file(), "person.gait_file",
           f"{p.gait_file} does not exist")
    c = s.contact
    _in(c.friction, 0.05, 2.0, "contact.friction")
    _in(c.stiffness, 1e3, 1e8, "contact.stiffness", " N/m")
    _in(c.relaxation_time, 0.0, 1.0, "contact.relaxation_time", " s")
    _in(c.sole_friction, 0.05, 2.0, "contact.sole_friction")
    _in(c.sole_stiffness, 1e3, 1e8, "contact.sole_stiffness", " N/m")
    _in(c.sole_relaxation_time, 0.0, 1.0, "contact.sole_relaxation_time", " s")
    _check(s.params_file == "" or Path(s.params_file).is_file(), "params_file",
           f"{s.params_file} does not exist")
    _check(isinstance(s.visualize, bool), "visualize", "must be true or false")
    return s


def load_subjects(path: str | Path | None = None) -> dict[str, Subject]:
    """The named subjects of ``models/subjects.yaml``."""
    path = Path(path) if path else SUBJECTS_FILE
    if not path.is_file():
        raise ScenarioError(f"subjects file: {path} does not exist")
    raw = yaml.safe_load(path.read_text()) or {}
    out = {}
    for entry in raw.get("subjects", []):
        try:
            sub = yaml_load_typed(schema=Subject, data=yaml.safe_dump(entry),
                                  defaults=Subject())
        except RuntimeError as e:
            raise ScenarioError(f"subjects file {path}: {e}") from e
        out[sub.name] = sub
    return out


def _override_to_yaml(item: str) -> str:
    if "=" not in item:
        raise ScenarioError(f"override {item!r}: expected key=value")
    key, value = item.split("=", 1)
    key = key.strip()
    if not key or any(not k.isidentifier() for k in key.split(".")):
        raise ScenarioError(f"override {item!r}: bad key {key!r}")
    raw = value.strip()
    try:
        # YAML 1.1 reads on/off/yes/no as booleans; here they are strings
        # (drive=on), booleans are spelled true/false.
        if raw.lower() in ("on", "off", "yes", "no", "y", "n"):
            parsed = raw
        else:
            parsed = yaml.safe_load(value) if raw != "" else ""
    except yaml.YAMLError as e:
        raise ScenarioError(f"override {item!r}: value is not YAML: {e}") from e
    node = parsed
    for k in reversed(key.split(".")):
        node = {k: node}
    return yaml.safe_dump(node)


def load_scenario(path: str | Path | None = None,
                  overrides: Sequence[str] = (), *,
                  validate: bool = True) -> Scenario:
    """Defaults <- ``path`` (YAML) <- each ``key=value`` override in order.

    ``None`` path means the built-in defaults (equal to
    ``models/scenarios/default.yaml``). Unknown keys and type errors raise
    :class:`ScenarioError`.
    """
    s = Scenario()
    if path is not None:
        path = Path(path)
        if not path.is_file():
            raise ScenarioError(f"scenario file: {path} does not exist")
        try:
            s = yaml_load_typed(schema=Scenario, filename=str(path), defaults=s)
        except RuntimeError as e:
            raise ScenarioError(f"scenario file {path}: {e}") from e
    subjects = None
    for item in overrides:
        key, _, value = item.partition("=")
        if key.strip() == "subject" and "{" not in value:
            subjects = subjects or load_subjects()
            name = value.strip()
            if name not in subjects:
                raise ScenarioError(f"subject: unknown subject {name!r}; "
                                    f"known: {sorted(subjects)}")
            s = dc.replace(s, subject=dc.replace(subjects[name]))
            continue
        try:
            s = yaml_load_typed(schema=Scenario, data=_override_to_yaml(item),
                                defaults=s)
        except RuntimeError as e:
            raise ScenarioError(f"override {item!r}: {e}") from e
    return validate_scenario(s) if validate else s


def scenario_to_yaml(s: Scenario) -> str:
    """Every field of ``s`` as YAML (loads back to an equal Scenario)."""
    return yaml_dump_typed(s)
