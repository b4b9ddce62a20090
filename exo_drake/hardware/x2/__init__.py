"""The Fourier ExoMotus-X2 on its CAN bus: the CANopen bridge
(``exo-drake x2-bridge``) and the simulated X2 network (``exo-drake
sim-x2-can``). docs/x2.md has the facts carried over from CORC, the
conventions, the faults and the first-run checklist."""
