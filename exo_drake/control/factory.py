"""The one controller factory: :func:`make_controller` from a
:class:`~exo_drake.config.controller.ControllerConfig`.

Simulation (:mod:`exo_drake.runs.simulation`), the LCM lockstep run and
``exo-drake hardware`` all build their controller here, so the same config
gives the same controller everywhere. The config (kind, mode, form,
observer, estimator options, solver) is the ``controller`` section of the
scenario (:mod:`exo_drake.config.controller` documents its fields); it
lives below the controllers so the scenario can embed it.
"""


import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from exo_drake.control.diagrams import (SIMPLIFIED_NAME, WECC_NAME,
                                        make_simplified_controller,
                                        make_wecc_controller)
from exo_drake.config.controller import (FORMS, ControllerConfig,
                                         ControllerConfigError,
                                         EstimatorOptions,
                                         load_controller_config)
from exo_drake.dynamics.whole_body import WholeBodyDynamics
from exo_drake.config.params import ExoParams, validated_once
from exo_drake.ports import COMMAND_PORT

__all__ = ["ControllerConfig", "ControllerConfigError", "EstimatorOptions",
           "FORMS", "SIMPLIFIED_NAME", "WECC_NAME", "load_controller_config",
           "make_controller", "make_observer", "make_simplified_controller",
           "make_wecc_controller"]


def make_observer(controller: Diagram) -> Diagram:
    """``controller`` with its ``motor_torque`` replaced by zeros (the
    other outputs, the estimate included, unchanged)."""
    b = DiagramBuilder()
    c = b.AddNamedSystem("observed", controller)
    for i in range(c.num_input_ports()):
        inp = c.get_input_port(i)
        b.ExportInput(inp, inp.get_name())
    zero = b.AddNamedSystem("zero_command",
                            ConstantVectorSource(np.zeros(COMMAND_PORT[1])))
    b.ExportOutput(zero.get_output_port(), COMMAND_PORT[0])
    for i in range(c.num_output_ports()):
        port = c.get_output_port(i)
        if port.get_name() != COMMAND_PORT[0]:
            b.ExportOutput(port, port.get_name())
    d = b.Build()
    d.set_name(f"{controller.get_name()}_observer")
    return d


def make_controller(config: ControllerConfig, params: ExoParams, *,
                    dynamics: WholeBodyDynamics | None = None) -> Diagram:
    """The controller Diagram ``config`` describes, for the (subject-fitted)
    ``params``, with the port contract of :mod:`exo_drake.ports`.
    ``dynamics``: a :class:`WholeBodyDynamics` of ``params`` to share.

    ``config`` is checked against the params' control period and
    ``params`` validated once (:func:`~exo_drake.config.params.validated_once`:
    the blocks built here do not check them again)."""
    config.validate(control_period=params.control_period)
    with validated_once(params):
        if config.kind == "simplified":
            ctrl = make_simplified_controller(
                params, form=config.form, mode=config.mode,
                use_horizontal_grf=config.use_horizontal_grf,
                include_rotor_inertia=config.include_rotor_inertia,
                haptic_filter_order=config.haptic_filter_order)
        else:
            e = config.estimator
            ctrl = make_wecc_controller(
                params, form=config.form, mode=config.mode,
                use_horizontal_grf=config.use_horizontal_grf,
                qp_solver=config.solver,
                include_rotor_inertia=config.include_rotor_inertia,
                estimator_method=e.method, estimator_inertia=e.inertia,
                acceleration_cutoff_hz=float(e.acceleration_cutoff_hz),
                haptic_filter_order=config.haptic_filter_order,
                dynamics=dynamics)
    return make_observer(ctrl) if config.observer else ctrl
