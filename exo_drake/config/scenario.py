"""Scenario of a simulated trial, in the style of Drake's
``examples/hardware_sim/scenario.h``: one dataclass tree -- the trial, the
station's person, cuffs, sensors and contact, the controller
(:class:`~exo_drake.config.controller.ControllerConfig`) and Drake's own
``MultibodyPlantConfig``, ``SimulatorConfig``, ``DrakeLcmParams`` and
``VisualizationConfig`` -- loaded with ``yaml_load_typed``, then
``dotted.key=<YAML value>`` overrides through the same loader::

    s = load_scenario("models/scenarios/default.yaml",
                      ["subject=light", "plant_config.time_step=0.001"])

:data:`SHORTHANDS` keep the earlier flat spellings working (``controller:
simplified`` is ``{kind: simplified, form: fused, observer: false}``; the
table: docs/architecture.md, "Simulation station, ..."). Validated once, at
load (:func:`load_scenario`; :func:`validate_scenario` for one built in
code), one-line :class:`ScenarioError` s; :func:`scenario_to_yaml` writes
every field and loads back to an equal scenario.
"""

# No `from __future__ import annotations`: yaml_load_typed reads the
# dataclass field types, which must be real types, not strings.
import dataclasses as dc
from pathlib import Path
from typing import Any, Callable, Dict, Sequence

import yaml
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.lcm import DrakeLcmParams
from pydrake.multibody.plant import MultibodyPlantConfig
from pydrake.systems.analysis import SimulatorConfig
from pydrake.visualization import VisualizationConfig

from exo_drake.config.controller import ControllerConfig
from exo_drake.config.checker import short
from exo_drake.config.scenario_files import Origin, files_beside
from exo_drake.config.scenario_table import ScenarioError, validate_scenario
from exo_drake.config.params import MODELS_DIR
from exo_drake.config.yaml_io import read_yaml, safe_load, yaml_error_message
from exo_drake.ports import DEFAULT_LCM_URL

SCENARIO_DIR = MODELS_DIR / "scenarios"
DEFAULT_SCENARIO_FILE = SCENARIO_DIR / "default.yaml"
SUBJECTS_FILE = MODELS_DIR / "subjects.yaml"

TIME_STEP = 0.0015      # s, the discrete plant's step (the convergence test
                        # picks it: tests/test_time_step.py)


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
class LoadCellOptions:
    """Two-axis load cells between each shoe and its footplate (not on the
    X2 as sold); their error class: station/load_cells.py."""

    enabled: bool = False
    range_n: float = 2000.0    # N, nominal load (a heavy subject's impact)
    accuracy: float = 0.005    # offset within ± accuracy × range per axis
    crosstalk: float = 0.01    # × the other axis's force, sign drawn per axis
    noise_std: float = 2.0     # N per axis and sample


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
    load_cells: LoadCellOptions = dc.field(default_factory=LoadCellOptions)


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
    fraction of body weight the feed-forward leaves to the rails.

    ``impedance``: "uniform" = ``joint_stiffness``/``joint_damping`` on
    every leg joint in every phase; "literature" = stance and swing values
    of ``impedance_file`` (models/person_impedance.yaml, sourced there;
    station/person_impedance.py), reached after the first stride from the
    uniform gains over ``relax_strides`` strides (0: literature from the
    start). ``learn_feedforward``: the feed-forward
    learnt stride to stride from the person's feedback torque with gain
    ``learning_gain`` (station/person_learning.py)."""

    motion: str = "walk"                 # "walk" | "stand" | "stand_left"
    joint_stiffness: float = 6.0         # N m/(rad kg), hips, knees, ankles
    joint_damping: float = 0.3           # N m s/(rad kg)
    rail_stiffness: float = 5.0e4        # N/m, pelvis x and z
    rail_damping: float = 5.0e3          # N s/m
    trunk_stiffness: float = 5.0e3       # N m/rad, trunk pitch
    trunk_damping: float = 5.0e2         # N m s/rad
    rail_weight_support: float = 0.1
    gait_file: str = ""                  # "" = models/gait_reference.yaml
    impedance: str = "uniform"           # "uniform" | "literature"
    impedance_file: str = ""             # "" = models/person_impedance.yaml
    relax_strides: float = 3.0           # literature: uniform -> literature
    learn_feedforward: bool = False
    learning_gain: float = 0.5           # L of the stride-to-stride update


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



def default_plant_config() -> MultibodyPlantConfig:
    """The station's plant: discrete, step :data:`TIME_STEP`, SAP point
    contact (the per-point stiffness, friction and relaxation time are
    :class:`ContactOptions`); Drake's defaults otherwise."""
    return MultibodyPlantConfig(time_step=TIME_STEP,
                                discrete_contact_approximation="sap",
                                contact_model="point")


def default_visualization() -> VisualizationConfig:
    """Meshcat shows the illustration geometry only (what ``--meshcat``
    and ``--record`` always showed); Drake's defaults otherwise."""
    return VisualizationConfig(publish_proximity=False,
                               publish_contacts=False, publish_inertia=False)


@dc.dataclass(eq=False)
class Scenario:
    """One simulated trial (Section IV: treadmill 1.1 km/h, 40 bpm).

    ``plant_config``, ``simulator_config``, ``lcm_buses`` and
    ``visualization`` are Drake's own structs, as in Drake's
    ``examples/hardware_sim/scenario.h``: ``lcm_buses["default"]`` is the
    bus of ``exo-drake hardware`` and ``sim-hardware`` (``--lcm-url``
    overrides it); ``visualization`` says what Meshcat shows when a command
    starts it (``--meshcat``, ``--record``): ``publish_illustration``,
    ``publish_proximity``, ``publish_contacts``, ``publish_period``, the
    colours, ``delete_on_initialization_event`` and
    ``enable_alpha_sliders`` (no LCM visualisation messages are sent, no
    Meshcat is started otherwise)."""

    subject: Subject = dc.field(default_factory=Subject)
    controller: ControllerConfig = dc.field(default_factory=ControllerConfig)
    drive: str = "on"               # "on" | "no-drive"
    drive_model: str = "compliant"  # "compliant" (two-mass) | "rigid"
    speed_kmh: float = 1.1
    step_time: float = 1.5          # s between heel strikes (40 bpm)
    duration: float = 10.0          # s
    seed: int = 0
    sensors: SensorOptions = dc.field(default_factory=SensorOptions)
    cuffs: Cuffs = dc.field(default_factory=Cuffs)
    person: PersonOptions = dc.field(default_factory=PersonOptions)
    contact: ContactOptions = dc.field(default_factory=ContactOptions)
    params_file: str = ""           # exo parameters; "" = models/x2_params.yaml
    plant_config: MultibodyPlantConfig = dc.field(
        default_factory=default_plant_config)
    simulator_config: SimulatorConfig = dc.field(
        default_factory=SimulatorConfig)
    lcm_buses: Dict[str, DrakeLcmParams] = dc.field(
        default_factory=lambda: {"default": DrakeLcmParams(
            lcm_url=DEFAULT_LCM_URL)})
    visualization: VisualizationConfig = dc.field(
        default_factory=default_visualization)

    @property
    def speed(self) -> float:
        """Treadmill speed [m/s]."""
        return self.speed_kmh / 3.6

    @property
    def time_step(self) -> float:
        """The plant step [s] (``plant_config.time_step``)."""
        return self.plant_config.time_step

    @property
    def controller_name(self) -> str:
        """``wecc``, ``simplified`` or ``none`` (an observer: zero command),
        as in metrics.json and run-folder names."""
        return self.controller.name

    def __eq__(self, other) -> bool:
        if not isinstance(other, Scenario):
            return NotImplemented
        return scenario_to_yaml(self) == scenario_to_yaml(other)

    __hash__ = None  # type: ignore[assignment]  # mutable: unhashable

    def __reduce__(self):
        """Pickled as its YAML (Drake's structs do not pickle; the worker
        processes of experiments and sweeps receive scenarios)."""
        return (_scenario_from_yaml, (scenario_to_yaml(self),))


def _scenario_from_yaml(text: str) -> Scenario:
    """The scenario :func:`scenario_to_yaml` wrote, as it was (not
    validated again)."""
    return yaml_load_typed(schema=Scenario, data=text,
                           retain_map_defaults=False)


def _check(ok: bool, field: str, msg: str) -> None:
    if not ok:
        raise ScenarioError(f"{field}: {msg}")


def load_subjects(path: str | Path | None = None) -> dict[str, Subject]:
    """The named subjects of ``models/subjects.yaml``."""
    path = Path(path) if path else SUBJECTS_FILE
    if not path.is_file():
        raise ScenarioError(f"subjects file: {path} does not exist")
    raw = safe_load(read_yaml(path)) or {}
    out = {}
    for entry in raw.get("subjects", []):
        try:
            sub = yaml_load_typed(schema=Subject, data=yaml.safe_dump(entry),
                                  defaults=Subject())
        except RuntimeError as e:
            raise ScenarioError(f"subjects file {path}: {e}") from e
        out[sub.name] = sub
    return out


# -- shorthands ---------------------------------------------------------------
# The controller conditions of the experiments by their names.
CONTROLLER_SHORTHANDS = {
    "wecc": {"kind": "wecc", "form": "fused", "observer": False},
    "simplified": {"kind": "simplified", "form": "fused", "observer": False},
    "none": {"kind": "wecc", "form": "fused", "observer": True},
}


def _controller_shorthand(v) -> dict:
    _check(isinstance(v, str) and v in CONTROLLER_SHORTHANDS, "controller",
           f"must be one of {list(CONTROLLER_SHORTHANDS)} or a mapping of "
           f"ControllerConfig fields, got {short(v)}")
    return {"controller": dict(CONTROLLER_SHORTHANDS[v])}


def _subject_shorthand(v) -> dict:
    subjects = load_subjects()
    _check(v in subjects, "subject",
           f"unknown subject {short(v)}; known: {sorted(subjects)}")
    return {"subject": dc.asdict(subjects[v])}


def _retired(name: str, default) -> Callable[[Any], dict]:
    def expand(v) -> dict:
        _check(v == default and type(v) is type(default), name,
               f"no longer a scenario field (Meshcat: --meshcat / --record, "
               f"what it shows: visualization.*); only {default!r} is "
               f"accepted (old run folders), got {short(v)}")
        return {}
    return expand


# shorthand key -> (applies to a scalar value only, expansion). The one
# table of the old flat spellings (module docstring).
SHORTHANDS: dict[str, tuple[bool, Callable[[Any], dict]]] = {
    "controller": (True, _controller_shorthand),
    "mode": (False, lambda v: {"controller": {"mode": v}}),
    "time_step": (False, lambda v: {"plant_config": {"time_step": v}}),
    "lcm_url": (False, lambda v: {"lcm_buses": {"default": {"lcm_url": v}}}),
    "subject": (True, _subject_shorthand),
    "visualize": (False, _retired("visualize", False)),
    "record_html": (False, _retired("record_html", "")),
}
# shorthand key -> the scenario fields it sets (sweeps: a field swept once).
SHORTHAND_FIELDS = {
    "controller": ("controller.kind", "controller.form", "controller.observer"),
    "mode": ("controller.mode",),
    "time_step": ("plant_config.time_step",),
    "lcm_url": ("lcm_buses.default.lcm_url",),
    "subject": ("subject",),
    "visualize": (), "record_html": (),
}


def override_fields(key: str) -> tuple[str, ...]:
    """The dotted scenario fields an override ``key`` sets (a shorthand's
    fields, else ``key``)."""
    return SHORTHAND_FIELDS.get(key.strip(), (key.strip(),))


def fields_clash(a: str, b: str) -> bool:
    """Whether overrides of keys ``a`` and ``b`` set a field in common
    (the shorthands by the fields they stand for: ``controller`` and
    ``controller.kind``, ``mode`` and ``controller.mode``, ``subject`` and
    ``subject.body_mass`` clash)."""
    return any(x == y or x.startswith(y + ".") or y.startswith(x + ".")
               for x in override_fields(a) for y in override_fields(b))


def _merge(into: dict, new: dict) -> dict:
    for k, v in new.items():
        if isinstance(v, dict) and isinstance(into.get(k), dict):
            _merge(into[k], v)
        else:
            into[k] = v
    return into


def expand_shorthands(data: dict) -> dict:
    """``data`` (a scenario as YAML data) with the :data:`SHORTHANDS` at
    its top level replaced by the fields they stand for."""
    out: dict = {}
    for k, v in data.items():
        short = SHORTHANDS.get(k)
        if short is not None and not (short[0] and isinstance(v, dict)):
            _merge(out, short[1](v))
        else:
            _merge(out, {k: v})
    return out


def _override_data(item: str) -> dict:
    if "=" not in item:
        raise ScenarioError(f"override {short(item)}: expected key=value")
    key, value = item.split("=", 1)
    key = key.strip()
    if not key or any(not k.isidentifier() for k in key.split(".")):
        raise ScenarioError(f"override {short(item)}: bad key {short(key)}")
    raw = value.strip()
    try:
        # YAML 1.1 reads on/off/yes/no as booleans; here they are strings
        # (drive=on), booleans are spelled true/false.
        if raw.lower() in ("on", "off", "yes", "no", "y", "n"):
            parsed = raw
        else:
            parsed = safe_load(value) if raw != "" else ""
    except ValueError as e:   # over a bound, an integer too long
        raise ScenarioError(f"override {short(item)}: "
                            f"{str(e).splitlines()[0][:200]}") from None
    except yaml.YAMLError as e:
        raise ScenarioError(f"override {short(item)}: value is not YAML: "
                            f"{str(e).splitlines()[0]}") from None
    node: Any = parsed
    for k in reversed(key.split(".")):
        node = {k: node}
    return node


def _override_to_yaml(item: str) -> str:
    """An override ``dotted.key=value`` as the YAML snippet it stands for
    (no shorthands expanded: also used for the exo parameters)."""
    return yaml.safe_dump(_override_data(item))


def _load_data(data, s: Scenario, where: str) -> Scenario:
    """``s`` with the YAML data ``data`` (shorthands expanded) loaded on
    top; ScenarioError (one line, ``where``: the field) if it cannot be."""
    if data is None:
        return s
    if not isinstance(data, dict):
        raise ScenarioError(f"{where}: must be a mapping of scenario fields, "
                            f"got {short(data)}")
    try:
        text = yaml.safe_dump(expand_shorthands(data))
    except ScenarioError as e:
        raise ScenarioError(f"{where}: {e}") from None
    try:
        return yaml_load_typed(schema=Scenario, data=text, defaults=s)
    except (RuntimeError, ValueError, TypeError) as e:
        raise ScenarioError(f"{where}: "
                            f"{yaml_error_message(Scenario, text, s, e)}") \
            from None


def load_scenario(path: str | Path | None = None,
                  overrides: Sequence[str] = (), *,
                  validate: bool = True, recorded: bool = False) -> Scenario:
    """Defaults <- ``path`` (YAML) <- each ``key=value`` override in order,
    the :data:`SHORTHANDS` expanded in both; then validated (once).

    ``None`` path means the built-in defaults (equal to
    ``models/scenarios/default.yaml``). Every failure -- a missing file,
    YAML syntax, an unknown key, a value of the wrong type or out of range,
    a YAML over the bounds of :mod:`~exo_drake.config.yaml_io` -- raises
    :class:`ScenarioError`, one line naming the file or override and the
    field, the value cut short. The file names files and LCM buses as
    :mod:`~exo_drake.config.scenario_files` allows (``recorded``: a run's
    ``scenario.yaml``, read to analyse the run: checked when it was made).
    """
    s = Scenario()
    folder = None
    if path is not None:
        path = Path(path)
        where = f"scenario file {path}"
        if not path.is_file():
            raise ScenarioError(f"scenario file: {path} does not exist")
        try:
            data = safe_load(read_yaml(path))
        except OSError as e:
            raise ScenarioError(f"{where}: cannot read ({e.strerror or e})") \
                from None
        except (yaml.YAMLError, ValueError) as e:  # ValueError: the bounds
            raise ScenarioError(
                f"{where}: {yaml_error_message(Scenario, '', s, e)}") from None
        folder = path.absolute().parent
        s = files_beside(_load_data(data, s, where), folder)
    for item in overrides:
        s = _load_data(_override_data(item), s, f"override {short(item)}")
    given = frozenset(f for item in overrides
                      for f in override_fields(item.partition("=")[0]))
    return validate_scenario(s, origin=Origin(None if recorded else folder,
                                              given)) if validate else s


def scenario_to_yaml(s: Scenario) -> str:
    """Every field of ``s`` as YAML (loads back to an equal Scenario)."""
    return yaml_dump_typed(s)
