"""The one place the project starts Meshcat, and the wait that keeps it
serving after a run.

Meshcat listens on ``localhost`` unless a host is asked for (the viewer
then serves nobody but this machine; ``--meshcat-host 0.0.0.0`` opens it to
the network on purpose). Its port is Drake's default choice (7000-7099, the
first free one) unless given.
"""

from __future__ import annotations

import time
from typing import Callable

from pydrake.geometry import Meshcat, MeshcatParams

from exo_drake.ports import MESHCAT_HOST


def start_meshcat(*, host: str = MESHCAT_HOST, port: int | None = None
                  ) -> Meshcat:
    """A Meshcat server on ``host`` (default localhost only) and ``port``
    (default: the first free one of Drake's range). ``ValueError`` naming
    the field for an empty host or a port outside 1024-65535."""
    if not isinstance(host, str) or not host.strip():
        raise ValueError(f"meshcat host: must be a host name or address, "
                         f"got {host!r}")
    if port is not None and not (isinstance(port, int) and 1024 <= port <= 65535):
        raise ValueError(f"meshcat port: must be in [1024, 65535], got {port!r}")
    params = MeshcatParams(host=host)
    if port is not None:
        params.port = port
    return Meshcat(params)


def serve_until_interrupted(meshcat: Meshcat, *,
                            say: Callable[[str], None] = print,
                            poll_s: float = 0.5,
                            stop: Callable[[], bool] | None = None) -> None:
    """Keep ``meshcat`` serving (its recording playable in the browser)
    until Ctrl-C or SIGTERM (a ``KeyboardInterrupt``), or until ``stop()``
    returns true (tests)."""
    say(f"Meshcat serving at {meshcat.web_url()} (the recording plays from "
        "the browser's Animations menu); Ctrl-C to stop")
    try:
        while stop is None or not stop():
            time.sleep(poll_s)
    except KeyboardInterrupt:
        pass
