"""Peak memory of ``exo-drake replay`` against the number of events in the log.

    python benchmarks/replay_memory.py [--events 0,500000,1000000,2000000]
        [--duration 1] [--json FILE]

Records a ``--duration`` s lockstep walk (``exo-drake sim-hardware
--lockstep``: its ``exo.lcmlog``, one status and one command a tick), then
writes logs holding those events plus N tiny events (one byte of data on
the status channel, as a flood of runt packets would leave in an
``lcm-logger`` recording; spread evenly between the real events) and
replays each with ``exo-drake replay LOG --no-plots``. Per N: the log's
size, the command's peak resident memory (``ru_maxrss`` of ``wait4``: that
process alone), its wall time, and what it printed about the commands
(every logged command must still be matched, at 0 Nm).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from exo_drake.hardware.lcm_log import read_events
from cli_module import CLI

_HEADER = struct.Struct(">IqqII")
_SYNC = 0xEDA1DA01


def write_log(path: Path, base, n_tiny: int) -> None:
    """``base`` events with ``n_tiny`` one-byte status events between them."""
    per = n_tiny / max(1, len(base))
    k, owed = 0, 0.0
    with open(path, "wb", buffering=1 << 20) as f:
        def put(ts, ch, data):
            nonlocal k
            c = ch.encode()
            f.write(_HEADER.pack(_SYNC, k, ts, len(c), len(data)) + c + data)
            k += 1
        for i, e in enumerate(base):
            put(e.timestamp, e.channel, e.data)
            owed += per
            while owed >= 1.0:
                put(e.timestamp, "EXO_STATUS", b"\x00")
                owed -= 1.0
        while k < len(base) + n_tiny:
            put(base[-1].timestamp, "EXO_STATUS", b"\x00")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--events", default="0,500000,1000000,2000000")
    ap.add_argument("--duration", type=float, default=1.0)
    ap.add_argument("--json", metavar="FILE")
    args = ap.parse_args(argv)
    counts = [int(x) for x in args.events.split(",")]
    rows = []
    with tempfile.TemporaryDirectory(prefix="replay-memory-") as tmp:
        tmp = Path(tmp)
        base_dir = tmp / "base"
        p = subprocess.run([sys.executable, "-m", CLI,
                            "sim-hardware", "--lockstep", "--duration",
                            str(args.duration), "--out", str(base_dir)],
                           capture_output=True, text=True)
        assert p.returncode == 0, p.stderr[-2000:]
        base = read_events(base_dir / "exo.lcmlog")
        for n in counts:
            log = tmp / f"big{n}.lcmlog"
            write_log(log, base, n)
            size = log.stat().st_size
            t0 = time.perf_counter()
            proc = subprocess.Popen(
                [sys.executable, "-m", CLI, "replay", str(log),
                 "--scenario", str(base_dir / "scenario.yaml"), "--no-plots",
                 "--out", str(tmp / f"replay{n}")],
                stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
            out = proc.stdout.read().decode(errors="replace")
            _, status, ru = os.wait4(proc.pid, 0)
            wall = time.perf_counter() - t0
            m = re.search(r"replayed vs logged commands: (\d+) matched, max "
                          r"\|difference\| (\S+) Nm", out)
            rows.append({"events": len(base) + n, "tiny_events": n,
                         "log_mb": round(size / 2 ** 20, 1),
                         "returncode": os.waitstatus_to_exitcode(status),
                         "peak_mb": round(ru.ru_maxrss / 1024),
                         "wall_s": round(wall, 1),
                         "matched": int(m.group(1)) if m else None,
                         "max_diff_nm": m.group(2) if m else None,
                         "tail": out.strip().splitlines()[-1][-200:]
                         if out.strip() else ""})
            print(json.dumps(rows[-1]), flush=True)
            log.unlink()
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
