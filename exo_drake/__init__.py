"""exo_drake: WECC and the simplified interaction-torque controller on Drake."""

__version__ = "0.1.0"
