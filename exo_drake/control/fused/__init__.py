"""The fused ticks: every block's step in one LeafSystem (``tick``: the
shape both share; ``wecc``, ``simplified``)."""
