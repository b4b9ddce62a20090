"""The exo over LCM: message types (``lcmtypes``), the status decoder, the
command encoder and the hardware interface Diagram with the same ports as
the simulated station (``interface``). See docs/architecture.md,
"Hardware over LCM"."""
