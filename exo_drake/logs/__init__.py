"""Floor 1: the log schema, gait-cycle segmentation and per-cycle metrics (pure numpy, no Drake Diagrams)."""
