"""Which controller runs: :class:`ControllerConfig`, a plain dataclass with
no dependency on the controller code, so that the scenario
(:mod:`exo_drake.config.scenario`, a floor below the controllers) embeds
it and :func:`exo_drake.control.factory.make_controller` builds from it.
Loadable with ``pydrake.common.yaml.yaml_load_typed``:

    kind: wecc                 # wecc (Fig. 4) | simplified (Appendix A)
    mode: transparent          # transparent | haptic (eq. 28)
    form: fused                # fused (one LeafSystem, what runs) |
                               # diagram (one LeafSystem per block)
    observer: false            # true: command zero torque, still estimate
    use_horizontal_grf: true   # false: insole / FSR GRFs, γ = 0
    solver: osqp               # osqp (persistent workspace) | drake
    include_rotor_inertia: true
    haptic_filter_order: 1     # 1 | 2 (Section IV-B's 5 Hz low-pass)
    estimator:
      method: bounded          # bounded | eq19 (the literal solve)
      inertia: none            # none (the paper, eq. 15) | commanded |
                               # measured
      acceleration_cutoff_hz: 10.0   # the low-pass of "measured"

Both forms give the same outputs (tests/test_wecc_tick.py,
tests/test_simplified_tick.py), for either kind. ``observer`` is the
no-controller and no-drive conditions of the experiments: the controller
runs and logs its estimate, its command is replaced by zeros.

(No ``from __future__ import annotations`` here: ``yaml_load_typed`` reads
the field types.)
"""

import dataclasses as dc
import math

from pydrake.common.yaml import yaml_load_typed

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
        """Raise :class:`ControllerConfigError` naming the first bad field
        (``prefix`` + its name, e.g. ``controller.kind``) and its allowed
        values; returns ``self``."""
        p = prefix
        _one_of(self.kind, KINDS, p + "kind")
        _one_of(self.mode, MODES, p + "mode")
        _one_of(self.form, FORMS, p + "form")
        for name in ("observer", "use_horizontal_grf",
                     "include_rotor_inertia"):
            if not isinstance(getattr(self, name), bool):
                raise ControllerConfigError(
                    f"{p}{name}: must be true or false, got "
                    f"{getattr(self, name)!r}")
        _one_of(self.solver, SOLVERS, p + "solver")
        _one_of(self.haptic_filter_order, FILTER_ORDERS,
                p + "haptic_filter_order")
        e = self.estimator
        _one_of(e.method, METHODS, p + "estimator.method")
        _one_of(e.inertia, INERTIAS, p + "estimator.inertia")
        nyquist = 0.5 / control_period
        c = e.acceleration_cutoff_hz
        if not (isinstance(c, (int, float)) and not isinstance(c, bool)
                and math.isfinite(c) and 0 < c < nyquist):
            raise ControllerConfigError(
                f"{p}estimator.acceleration_cutoff_hz: must be in (0, "
                f"{nyquist:g}) Hz, got {c!r}")
        if self.kind == "simplified" and (
                e != EstimatorOptions() or self.solver != "osqp"):
            raise ControllerConfigError(
                f"{p}estimator, {p}solver: options of the WECC controller; "
                "the simplified controller has neither (leave the defaults)")
        return self


def _one_of(x, allowed, field: str) -> None:
    if isinstance(x, bool) or x not in allowed:
        raise ControllerConfigError(
            f"{field}: must be one of {list(allowed)}, got {x!r}")


def load_controller_config(text: str) -> ControllerConfig:
    """A validated :class:`ControllerConfig` from YAML text
    (``yaml_load_typed``; unknown keys are an error)."""
    try:
        cfg = yaml_load_typed(schema=ControllerConfig, data=text)
    except RuntimeError as e:
        raise ControllerConfigError(str(e).splitlines()[0]) from None
    return cfg.validate()
