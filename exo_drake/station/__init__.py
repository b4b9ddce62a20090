"""The plant side in simulation: the X2 exo, the simulated person, cuffs,
drives and sensors as one Diagram with the port contract of
``exo_drake.ports``, built from ``exo_drake.config.scenario`` (see
docs/architecture.md, "Simulation station")."""

from exo_drake.station.station import Station, make_station  # noqa: F401
