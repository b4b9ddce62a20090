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
    estimator: {method: bounded, inertia: none, acceleration_cutoff_hz: 10.0,
                foot_forces: plates, inertia_gain: 1.0}
    double_stance: blended     # blended (the paper's α-blend in the QP) |
                               # closed_chain (control/blocks/closed_chain.py)
    closed_chain: {double_stance_mass_scale: 0.3, effort_weight: 0.05,
                   rock_threshold: 0.003, contact_share: 0.25,
                   contact_weight: 10000.0, friction: 0.8, ground_max: 3000.0}

The defaults are the paper's WECC; ``foot_forces: load_cells`` takes the
exo's own ankle forces in eqs. 16-17, ``inertia_gain`` is β of β M_i q̈, and
the closed-chain numbers are used only with ``double_stance: closed_chain``
(docs/architecture.md, "The closed-chain WECC", gives each one's physical
reason).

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
FOOT_FORCES = ("plates", "load_cells")
DOUBLE_STANCES = ("blended", "closed_chain")
FILTER_ORDERS = (1, 2)


class ControllerConfigError(ValueError):
    """A field of a :class:`ControllerConfig` out of range (one line)."""


@dc.dataclass
class EstimatorOptions:
    """The interaction-torque estimator (Section III-A)."""

    method: str = "bounded"      # "bounded" | "eq19"
    inertia: str = "none"        # "none" | "commanded" | "measured"
    acceleration_cutoff_hz: float = 10.0  # Hz, "measured" only
    foot_forces: str = "plates"  # "plates" | "load_cells" (eqs. 16-17)
    inertia_gain: float = 1.0    # β of β M_i q̈, in (0, 1]


@dc.dataclass
class ClosedChainOptions:
    """The closed-chain QP's numbers (double_stance "closed_chain";
    :class:`~exo_drake.control.blocks.closed_chain.ClosedChainConfig`)."""

    double_stance_mass_scale: float = 0.3  # × Table IV's double stance
    effort_weight: float = 0.05   # ε of ε |τ|², in the objective's units
    rock_threshold: float = 0.003  # m
    contact_share: float = 0.25   # plate share of a full contact
    contact_weight: float = 1.0e4  # W_c of the soft contact
    friction: float = 0.8         # μ of the ground force's cone
    ground_max: float = 3000.0    # N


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
    double_stance: str = "blended"
    closed_chain: ClosedChainOptions = dc.field(
        default_factory=ClosedChainOptions)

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
        ("estimator.foot_forces", one_of(*FOOT_FORCES)),
        ("estimator.inertia_gain", number(0.0, 1.0, lo_open=True)),
        ("double_stance", one_of(*DOUBLE_STANCES)),
        ("closed_chain.double_stance_mass_scale",
         number(0.0, 1.0, lo_open=True)),
        ("closed_chain.effort_weight", number(0.0, 10.0, lo_open=True)),
        ("closed_chain.rock_threshold",
         number(0.0, 0.05, lo_open=True, unit=" m")),
        ("closed_chain.contact_share", number(0.0, 1.0, lo_open=True)),
        ("closed_chain.contact_weight", number(0.0, 1e8, lo_open=True)),
        ("closed_chain.friction", number(0.0, 2.0, lo_open=True)),
        ("closed_chain.ground_max",
         number(0.0, 1e5, lo_open=True, unit=" N")),
        # the simplified controller has no estimator options and no QP
        ("estimator", rule(
            lambda e, c: c.kind != "simplified" or (
                e == EstimatorOptions() and c.solver == "osqp"),
            "options of the WECC controller; the simplified controller has "
            "neither (leave the defaults)", names=("estimator", "solver"))),
        ("double_stance", rule(
            lambda d, c: c.kind != "simplified" or (
                d == "blended" and c.closed_chain == ClosedChainOptions()),
            "options of the WECC's QP; the simplified controller has "
            "neither (leave the defaults)",
            names=("double_stance", "closed_chain"))),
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
