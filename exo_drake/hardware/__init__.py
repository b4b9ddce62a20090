"""The exo over LCM: message types (``lcmtypes``), the status decoder, the
command encoder and the hardware interface Diagram with the same ports as
the simulated station (``interface``); the LCM-driven controller loop
(``driven_loop``); the simulated exo that speaks LCM (``sim_robot``:
``robot_status`` encoder, ``robot_safety`` command gate; ``robot_loop``:
its tick and the status timing faults); the bus (``bus``), LCM event logs
(``lcm_log``) and loop statistics (``loop_stats``). Both sides in one
process in lockstep and the offline replay are runs
(``exo_drake.runs.lockstep``, ``exo_drake.runs.replay``). See
docs/architecture.md, "Hardware over LCM"."""
