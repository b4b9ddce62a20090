"""LCM message types of the exo (generated; sources in ``lcmtypes/*.lcm``).

``exo_lcm`` is lcm-gen output -- do not edit; run
``python -m exo_drake.hardware.regen_lcmtypes`` after changing a ``.lcm``
file. Re-exported here for convenience::

    from exo_drake.hardware.lcmtypes import exo_status, exo_command, exo_ready
"""

from .exo_lcm import (exo_command, exo_diagnostics, exo_ready, exo_status,
                      x2_robot_status)

__all__ = ["exo_status", "exo_command", "x2_robot_status", "exo_diagnostics",
           "exo_ready"]
