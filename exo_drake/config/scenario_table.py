"""The ranges of every scenario field (:mod:`exo_drake.config.scenario`),
for the one checker (:mod:`exo_drake.config.checker`): the allowed values,
:func:`scenario_table` (the controller's rows and those of Drake's config
structs inside it), :func:`validate_scenario` (called once per load) and
:func:`check_time_step` (the station's one check, against the parameters it
is built with); :class:`ScenarioError` is what they raise."""

from __future__ import annotations

import dataclasses as dc

from pydrake.systems.analysis import GetIntegrationSchemes

from exo_drake.config import checker
from exo_drake.config.checker import (BOOL, Table, number, one_of, rule,
                                      within)
from exo_drake.config.controller import controller_table
from exo_drake.config.scenario_files import Origin, file_rows, lcm_url_spec

DRIVE_MODELS = ("compliant", "rigid")
DRIVES = ("on", "no-drive")
GRF_MODES = ("force_plate", "insole")
MOTIONS = ("walk", "stand", "stand_left")
IMPEDANCES = ("uniform", "literature")
MAX_DURATION = 3600.0   # s, the longest trial (person_reference.py builds for it)
# Drake's discrete contact approximations (MultibodyPlantConfig); the
# station's geometry has point contact only (station.point_contact_only).
CONTACT_APPROXIMATIONS = ("sap", "similar", "lagged", "tamsi")
CONTACT_MODELS = ("point",)
SURFACE_REPRESENTATIONS = ("triangle", "polygon")


class ScenarioError(ValueError):
    """A scenario field is unknown, of the wrong type or out of range."""


def _time_step_rows(control_period: float) -> Table:
    """The plant step in [0.1, 5] ms and dividing the controller period
    (sensors are sampled every ``control_period``; 1 ms, 0.75 ms, 1.5 ms,
    3 ms all do for 3 ms)."""
    return (("time_step", number(1e-4, 5e-3, unit=" s")),
            ("time_step", rule(
                lambda h, c: abs(control_period / h
                                 - round(control_period / h)) < 1e-6,
                lambda h, c: f"must divide the control period "
                             f"{control_period:g} s (e.g. 0.001, 0.0015), "
                             f"got {h:g}")))


def check_time_step(h: float, control_period: float) -> None:
    """:class:`ScenarioError` unless the plant step ``h``
    (``plant_config.time_step``) suits ``control_period`` (the station's
    one check, against the parameters it is built with)."""
    checker.check(dc.make_dataclass("PlantStep", ["time_step"])(h),
                  _time_step_rows(control_period), ScenarioError,
                  prefix="plant_config.")


_CUFF_POSITIONS = {"trunk_brace": (0.0, 0.5), "thigh": (0.05, 0.95),
                   "shank": (0.05, 0.95), "foot_strap": (-0.05, 0.15)}


def scenario_table(s, *, control_period: float = 0.003,
                   origin: Origin = Origin()) -> Table:
    """The rows :func:`validate_scenario` checks for the scenario ``s``
    (the LCM buses' by name; the file fields and LCM URLs by ``origin``)."""
    return (
        ("subject.name", rule(lambda x, _: isinstance(x, str) and x != "",
                              "must be a non-empty string")),
        ("subject.body_mass", number(30.0, 150.0, unit=" kg")),
        ("subject.height", number(1.40, 2.10, unit=" m")),
        ("subject.thigh_length",
         number(0.30, 0.50, unit=" m (exo adjustment range)")),
        ("subject.shank_length",
         number(0.30, 0.50, unit=" m (exo adjustment range)")),
        *within("controller", controller_table(control_period)),
        ("drive", one_of(*DRIVES)),
        ("drive_model", one_of(*DRIVE_MODELS)),
        ("speed_kmh", number(0.0, 4.0, lo_open=True, unit=" km/h")),
        ("step_time", number(0.5, 3.0, unit=" s")),
        ("duration", number(0.0, MAX_DURATION, lo_open=True, unit=" s")),
        ("seed", number(0, (2 ** 32, "2^32"), hi_open=True, integer=True)),
        ("sensors.torque_noise_std", number(0.0, 10.0, unit=" Nm")),
        ("sensors.imu_pitch_noise_std", number(0.0, 0.5, unit=" rad")),
        ("sensors.imu_rate_noise_std", number(0.0, 5.0, unit=" rad/s")),
        ("sensors.imu_pitch_bias", number(-0.5, 0.5, unit=" rad")),
        ("sensors.imu_rate_bias", number(-1.0, 1.0, unit=" rad/s")),
        ("sensors.grf_mode", one_of(*GRF_MODES)),
        ("sensors.grf_noise_std", number(0.0, 200.0, unit=" N")),
        ("sensors.load_cells.enabled", BOOL),
        ("sensors.load_cells.range_n", number(100.0, 1e5, unit=" N")),
        ("sensors.load_cells.accuracy", number(0.0, 0.1)),
        ("sensors.load_cells.crosstalk", number(0.0, 0.1)),
        ("sensors.load_cells.noise_std", number(0.0, 100.0, unit=" N")),
        *((f"cuffs.{name}.{f}", spec)
          for name, (lo, hi) in _CUFF_POSITIONS.items()
          for f, spec in (
              ("stiffness", number(0.0, 1e6, lo_open=True, unit=" N/m")),
              ("damping", number(0.0, 1e5, unit=" N s/m")),
              ("torsional_stiffness", number(0.0, 1e5, unit=" N m/rad")),
              ("torsional_damping", number(0.0, 1e4, unit=" N m s/rad")),
              ("position", number(lo, hi)))),
        ("person.motion", one_of(*MOTIONS)),
        ("person.joint_stiffness",
         number(0.0, 100.0, lo_open=True, unit=" N m/(rad kg)")),
        ("person.joint_damping", number(0.0, 10.0, unit=" N m s/(rad kg)")),
        ("person.rail_stiffness", number(0.0, 1e7, lo_open=True, unit=" N/m")),
        ("person.rail_damping", number(0.0, 1e6, unit=" N s/m")),
        ("person.trunk_stiffness",
         number(0.0, 1e6, lo_open=True, unit=" N m/rad")),
        ("person.trunk_damping", number(0.0, 1e5, unit=" N m s/rad")),
        ("person.rail_weight_support", number(0.0, 1.0)),
        *file_rows("person.gait_file", origin),
        ("person.impedance", one_of(*IMPEDANCES)),
        *file_rows("person.impedance_file", origin),
        ("person.relax_strides", number(0.0, 100.0, unit=" strides")),
        ("person.learn_feedforward", BOOL),
        ("person.learning_gain", number(0.0, 1.0, lo_open=True)),
        ("contact.friction", number(0.05, 2.0)),
        ("contact.stiffness", number(1e3, 1e8, unit=" N/m")),
        ("contact.relaxation_time", number(0.0, 1.0, unit=" s")),
        ("contact.sole_friction", number(0.05, 2.0)),
        ("contact.sole_stiffness", number(1e3, 1e8, unit=" N/m")),
        ("contact.sole_relaxation_time", number(0.0, 1.0, unit=" s")),
        *file_rows("params_file", origin),
        # Drake's own config structs
        *within("plant_config", (
            *_time_step_rows(control_period),
            ("use_sampled_output_ports", BOOL),
            ("penetration_allowance", number(0.0, 1.0, lo_open=True, unit=" m")),
            ("stiction_tolerance", number(0.0, 1.0, lo_open=True, unit=" m/s")),
            ("contact_model", one_of(*CONTACT_MODELS)),
            ("discrete_contact_approximation", one_of(*CONTACT_APPROXIMATIONS)),
            ("sap_near_rigid_threshold", number(0.0, 1e3)),
            ("contact_surface_representation",
             one_of(*SURFACE_REPRESENTATIONS)),
            ("adjacent_bodies_collision_filters", BOOL))),
        *within("simulator_config", (
            ("integration_scheme",
             one_of(allowed=lambda c: GetIntegrationSchemes())),
            ("max_step_size", number(0.0, 1.0, lo_open=True, unit=" s")),
            ("accuracy", number(0.0, 1.0, lo_open=True)),
            ("use_error_control", BOOL),
            ("start_time", rule(lambda x, _: x == 0.0,
                                "must be 0 (the trial starts at t = 0)",
                                got=True)),
            ("target_realtime_rate",
             number(0.0, 1e3, unit=" (0: as fast as possible)")),
            ("publish_every_time_step", BOOL))),
        ("lcm_buses", rule(lambda b, _: "default" in b,
                           lambda b, _: f"must name a 'default' bus, got "
                                        f"{sorted(b)}")),
        *(row for name in s.lcm_buses for row in within(f"lcm_buses.{name}", (
            ("lcm_url", lcm_url_spec(f"lcm_buses.{name}.lcm_url", origin)),
            ("channel_suffix", rule(
                lambda x, _: x == "", "must be '' (the channels are "
                "--status-channel and --command-channel)", got=True)),
            ("defer_initialization", rule(lambda x, _: x is False,
                                          "must be false", got=True))))),
        *within("visualization", (
            ("lcm_bus", one_of(allowed=lambda v: sorted(s.lcm_buses))),
            ("publish_period", number(0.0, 1.0, lo_open=True, unit=" s")),
            *((f, BOOL) for f in (
                "publish_illustration", "publish_proximity",
                "publish_contacts", "enable_meshcat_creation",
                "delete_on_initialization_event", "enable_alpha_sliders")),
            ("publish_inertia", rule(
                lambda x, _: x is False, "must be false (the station's plant "
                "is inside its Diagram; no inertia visualizer)", got=True)),
            ("initial_proximity_alpha", number(0.0, 1.0)))),
    )


def validate_scenario(s, *, control_period: float = 0.003,
                      origin: Origin = Origin()):
    """``s``, or :class:`ScenarioError` naming the first field out of range
    (:func:`scenario_table`; :func:`load_scenario` calls it once per load,
    with the ``origin`` of the fields)."""
    return checker.check(s, scenario_table(s, control_period=control_period,
                                           origin=origin), ScenarioError)
