"""Batches of runs: parameter sweeps (one trial or the protocol per point)
and the virtual-mass tuning."""
