"""Which controller runs: :class:`ControllerConfig`, plain data (no
dependency on the controller code), so the scenario embeds it and
:func:`exo_drake.control.factory.make_controller` builds from it::

    kind: wecc                 # wecc (Fig. 4) | simplified (Appendix A)
    mode: transparent          # transparent | haptic (eq. 28)
    form: fused                # fused (what runs) | diagram (one system per block)
    observer: false            # true: command zero torque, still estimate
    use_horizontal_grf: true   # false: insole / FSR GRFs, γ = 0
    solver: osqp               # osqp | drake
    include_rotor_inertia: true
    haptic_filter_order: 1     # 1 | 2 (Section IV-B's 5 Hz low-pass)
    estimator: {method: bounded, inertia: none, acceleration_cutoff_hz: 10.0}

Both forms give the same outputs, for either kind; ``observer`` is the
experiments' no-controller and no-drive conditions.
"""

# No `from __future__ import annotations`: yaml_load_typed reads the
# dataclass field types, which must be real types, not strings.
import dataclasses as dc

from pydrake.common.yaml import yaml_load_typed

from exo_drake.config import checker
from exo_drake.config.checker import BOOL, Table, number, one_of, rule
from exo_drake.config.yaml_io import check_bounds

KINDS = ("wecc", "simplified")
MODES = ("transparent", "haptic")
FORMS = ("fused", "diagram")
SOLVERS = ("osqp", "drake")
METHODS = ("bounded", "eq19")
INERTIAS = ("none", "commanded", "measured")
FILTER_ORDERS = (1, 2)


class ControllerConfigError(ValueError):
    """A field of a :class:`ControllerConfig` out of range (one line)."""


@dc.dataclass
class EstimatorOptions:
    """The interaction-torque estimator (Section III-A)."""

    method: str = "bounded"      # "bounded" | "eq19"
    inertia: str = "none"        # "none" | "commanded" | "measured"
    acceleration_cutoff_hz: float = 10.0  # Hz, "measured" only


@dc.dataclass
class ControllerConfig:
    """Which controller, in which form (module docstring)."""

    kind: str = "wecc"
    mode: str = "transparent"
    form: str = "fused"
    observer: bool = False
    use_horizontal_grf: bool = True
    solver: str = "osqp"
    include_rotor_inertia: bool = True
    haptic_filter_order: int = 1
    estimator: EstimatorOptions = dc.field(default_factory=EstimatorOptions)

    @property
    def name(self) -> str:
        """The condition's name in logs and run folders: the kind, or
        ``"none"`` for an observer (zero command)."""
        return "none" if self.observer else self.kind

    def validate(self, *, control_period: float = 0.003,
                 prefix: str = "") -> "ControllerConfig":
        """``self``, or :class:`ControllerConfigError` naming the first bad
        field (``prefix`` + its name, e.g. ``controller.kind``) and its
        allowed values (:func:`controller_table`); the estimator's cutoff
        must be below the Nyquist frequency of ``control_period``."""
        return checker.check(self, controller_table(control_period),
                             ControllerConfigError, prefix=prefix)


def controller_table(control_period: float) -> Table:
    """The rows :meth:`ControllerConfig.validate` checks."""
    return (
        ("kind", one_of(*KINDS)),
        ("mode", one_of(*MODES)),
        ("form", one_of(*FORMS)),
        ("observer", BOOL),
        ("use_horizontal_grf", BOOL),
        ("include_rotor_inertia", BOOL),
        ("solver", one_of(*SOLVERS)),
        ("haptic_filter_order", one_of(*FILTER_ORDERS)),
        ("estimator.method", one_of(*METHODS)),
        ("estimator.inertia", one_of(*INERTIAS)),
        ("estimator.acceleration_cutoff_hz",
         number(0, 0.5 / control_period, lo_open=True, hi_open=True,
                unit=" Hz")),
        # the simplified controller has no estimator options and no QP
        ("estimator", rule(
            lambda e, c: c.kind != "simplified" or (
                e == EstimatorOptions() and c.solver == "osqp"),
            "options of the WECC controller; the simplified controller has "
            "neither (leave the defaults)", names=("estimator", "solver"))),
    )


def load_controller_config(text: str) -> ControllerConfig:
    """A validated :class:`ControllerConfig` from YAML text
    (``yaml_load_typed``; unknown keys are an error)."""
    try:
        cfg = yaml_load_typed(schema=ControllerConfig,
                              data=check_bounds(text))
    except (RuntimeError, ValueError) as e:
        raise ControllerConfigError(str(e).splitlines()[0]) from None
    return cfg.validate()
