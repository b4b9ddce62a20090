"""The X2 drives in simulation: torque saturation and true gear friction.

The one place where motor torque, friction and joint torque are related::

    I_r θ̈_d = τ_motor − τ_fric(θ̇_d) − τ_joint            rotor side
    τ_joint = k (θ_d − θ_link) + d (θ̇_d − θ̇_link)        compliant drive
    τ_joint = τ_motor − τ_fric(q̇) − I_r q̈               rigid drive
    τ_fric(θ̇) = c0 ⊙ tanh(θ̇ / band) + c1 ⊙ θ̇            Table III, resisting

τ_motor saturated at ±``limits.torque_max`` (80 Nm) by Drake's ``Saturation``;
band ``TRUE_COULOMB_BAND`` = 0.01 rad/s; I_r = ρ² I_rotor = 1.87 kg m² in the
plant's mass matrix. Both are C++ systems (:func:`make_drive`); "no-drive":
τ_motor = τ_fric = 0, I_r = 0. In full: docs/architecture.md, "Simulation
station, ...".
"""

from __future__ import annotations

import numpy as np
from pydrake.symbolic import Expression, MakeVectorVariable
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import (MatrixGain, Saturation,
                                        SymbolicVectorSystem)

from exo_drake.config.params import ExoParams

TRUE_COULOMB_BAND = 0.01  # rad/s


def true_friction(qdot, coulomb, viscous):
    """τ_fric = c0 ⊙ tanh(θ̇ / band) + c1 ⊙ θ̇ along the motion (subtracted
    from τ_motor). ``qdot``: numbers or pydrake.symbolic variables (the
    drive's C++ system is this expression)."""
    return (np.asarray(coulomb, float) * np.tanh(qdot / TRUE_COULOMB_BAND)
            + np.asarray(viscous, float) * qdot)


def make_drive(params: ExoParams, *, drive_on: bool, nq: int, nv: int,
               velocity_indices, actuator_order) -> Diagram:
    """Saturation and true friction of the four drives, in C++ (Drake
    primitives: nothing in Python runs at the plant step).

    Input ports:
        motor_torque (4): commanded τ_motor [Nm], [LH, LK, RH, RK].
        plant_state (nq + nv): the station plant's state.
    Output ports:
        actuation (4): saturated τ_motor in the exo instance's actuator
            order (to the plant's actuation input for the exo).
        generalized_force (nv): −τ_fric at the drive velocities (to the
            plant's applied-generalized-force input).
        motor_torque_applied (4), friction_torque (4): the current values,
            joint order, τ_fric positive along the motion.

    ``velocity_indices``: the plant velocities of the drive coordinates
    (exo_plant.drive_index_map); ``actuator_order[k]``: the joint of the
    exo instance's actuator k.

    Parts: a ``Saturation`` at ±``limits.torque_max`` (0 for no-drive); a
    ``MatrixGain`` picking the drive velocities out of the state into a
    ``SymbolicVectorSystem`` of :func:`true_friction` (zero for no-drive);
    ``MatrixGain`` permutation / scatter to the plant's inputs.
    """
    vi = np.asarray(velocity_indices, int)
    order = np.asarray(actuator_order, int)
    on = bool(drive_on)
    tmax = float(params.limits.torque_max) if on else 0.0
    b = DiagramBuilder()
    sat = b.AddNamedSystem("saturation", Saturation(np.full(4, -tmax),
                                                    np.full(4, tmax)))
    pick = np.zeros((4, nq + nv))
    pick[np.arange(4), nq + vi] = 1.0
    rates = b.AddNamedSystem("drive_rates", MatrixGain(pick))
    qdot = MakeVectorVariable(4, "qdot")
    with np.errstate(invalid="ignore"):   # numpy's object loops flag nothing real
        law = (true_friction(qdot, params.drive.coulomb, params.drive.viscous)
               if on else np.full(4, Expression(0.0)))
    friction = b.AddNamedSystem("friction",
                                SymbolicVectorSystem(input=qdot, output=law))
    b.Connect(rates.get_output_port(), friction.get_input_port())
    perm = np.zeros((4, 4))
    perm[np.arange(4), order] = 1.0
    to_act = b.AddNamedSystem("to_actuation", MatrixGain(perm))
    b.Connect(sat.get_output_port(), to_act.get_input_port())
    scatter = np.zeros((nv, 4))
    scatter[vi, np.arange(4)] = -1.0
    to_gf = b.AddNamedSystem("to_generalized_force", MatrixGain(scatter))
    b.Connect(friction.get_output_port(), to_gf.get_input_port())
    b.ExportInput(sat.get_input_port(), "motor_torque")
    b.ExportInput(rates.get_input_port(), "plant_state")
    b.ExportOutput(to_act.get_output_port(), "actuation")
    b.ExportOutput(to_gf.get_output_port(), "generalized_force")
    b.ExportOutput(sat.get_output_port(), "motor_torque_applied")
    b.ExportOutput(friction.get_output_port(), "friction_torque")
    d = b.Build()
    d.set_name("drive")
    return d
