"""The controller Diagrams (re-exported from :mod:`exo_drake.control.diagrams`).

``make_wecc_controller`` (WECC, Fig. 4) and ``make_simplified_controller``
(Appendix A, Fig. 13) share the port contract of :mod:`exo_drake.ports`.
"""

from exo_drake.control.diagrams import (SIMPLIFIED_NAME, WECC_NAME,
                                        make_simplified_controller,
                                        make_wecc_controller)

__all__ = ["make_wecc_controller", "make_simplified_controller", "WECC_NAME",
           "SIMPLIFIED_NAME"]
