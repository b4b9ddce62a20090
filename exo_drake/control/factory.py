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
from exo_drake.config.controller import (FORMS, KINDS, ControllerConfig,
                                         ControllerConfigError,
                                         EstimatorOptions,
                                         load_controller_config)
from exo_drake.dynamics.whole_body import WholeBodyDynamics
from exo_drake.config.params import ExoParams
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

    Preconditions: ``config`` and ``params`` were checked where they were
    loaded (the scenario, :func:`load_controller_config`,
    :func:`~exo_drake.config.params.load_params`); nothing here checks them
    again, the config is passed on whole."""
    if config.kind == "wecc":
        ctrl = make_wecc_controller(params, config, dynamics=dynamics)
    elif config.kind == "simplified":
        ctrl = make_simplified_controller(params, config)
    else:   # a config built in code, never loaded
        raise ControllerConfigError(f"kind: must be one of {list(KINDS)}, "
                                    f"got {config.kind!r}")
    return make_observer(ctrl) if config.observer else ctrl
