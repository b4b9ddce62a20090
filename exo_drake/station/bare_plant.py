"""The station's MultibodyPlant alone, the reference of the closed loop's
speed (``exo-drake bench``): exo + person + cuffs + ground + contact at the
scenario's plant step, the person driven by its C++ reference and
feed-forward (person_reference.py), the exo's actuation and the applied
generalized force fixed at zero; no Python system, no sensor, no
controller. It starts from the station's initial state
(:meth:`Station.set_initial_state`), so it walks the same gait as the
closed loop with a passive, frictionless exo.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from exo_drake.config.params import ExoParams
from exo_drake.station.person_reference import make_person_reference
from exo_drake.config.scenario import Scenario
from exo_drake.station.assembly import (StationPlant, add_station_plant,
                                        connect_person)
from exo_drake.station.station import make_station


@dc.dataclass
class BarePlant:
    diagram: object
    parts: StationPlant
    initial_state: np.ndarray      # plant [q, v] of the station's start

    def set_initial_state(self, root_context) -> None:
        plant = self.parts.plant
        plant.SetPositionsAndVelocities(
            plant.GetMyMutableContextFromRoot(root_context),
            self.initial_state)


def make_bare_plant(scenario: Scenario,
                    params: ExoParams | None = None) -> BarePlant:
    """The bare-plant Diagram of ``scenario`` (module doc)."""
    b = DiagramBuilder()
    sp = add_station_plant(b, scenario, params)
    plant, person, exo = sp.plant, sp.person, sp.exo
    order = [n for n, _ in sorted(person.actuators.items(),
                                  key=lambda kv: int(kv[1].index()))]
    ref = b.AddSystem(make_person_reference(sp.reference, sp.feedforward,
                                            actuator_order=order,
                                            phase_outputs=False))
    connect_person(b, sp, scenario, ref)   # no learning: no Python system
    n_exo = plant.num_actuated_dofs(exo.instance)
    zero = b.AddNamedSystem("zero_exo_actuation",
                            ConstantVectorSource(np.zeros(n_exo)))
    b.Connect(zero.get_output_port(),
              plant.get_actuation_input_port(exo.instance))
    diagram = b.Build()
    diagram.set_name("bare_plant")
    # The station's initial state (same plant layout: same builder code).
    station = make_station(scenario, params)
    ctx = station.diagram.CreateDefaultContext()
    station.set_initial_state(ctx, 0.0)
    x0 = station.plant.GetPositionsAndVelocities(
        station.plant.GetMyContextFromRoot(ctx))
    return BarePlant(diagram, sp, np.asarray(x0).copy())
