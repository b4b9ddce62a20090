"""Floor 1: the typed configs -- the X2's parameters (``params``), which
controller runs (``controller``) and the scenario (``scenario``)."""
