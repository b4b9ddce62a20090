"""The ``python -m`` name of exo-drake's command line for the attack and
fault benchmarks, which run the command line of the checkout they measure:
``exo_drake.cli.main`` since the layout step, ``exo_drake.cli`` before it
(so that the same script measures the code of either)."""

from __future__ import annotations

import importlib.util


def _cli_module() -> str:
    """``python -m`` name of the command line (``exo_drake.cli`` before the
    layout step, so that the same script measures that code too)."""
    try:
        importlib.util.find_spec("exo_drake.cli.main")
        return "exo_drake.cli.main"
    except (ImportError, AttributeError):
        return "exo_drake.cli"


CLI = _cli_module()
