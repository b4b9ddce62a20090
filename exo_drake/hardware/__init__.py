"""The exo over LCM: message types (``lcmtypes``), the status decoder, the
command encoder and the hardware interface Diagram with the same ports as
the simulated station (``interface``); the simulated exo that speaks LCM
(``sim_robot``: ``robot_status`` encoder, ``robot_safety`` command gate),
both sides in one process in lockstep (``lockstep``), LCM event logs
(``lcm_log``) and offline replay (``replay``). See docs/architecture.md,
"Hardware over LCM"."""
