"""Crafted scenario and parameter files against the commands that read them.

    python benchmarks/attack_inputs.py [ATTACK ...] [--json FILE]

Each attack writes its files into a fresh temporary folder and runs the
``exo-drake`` command a user would run on a file received from someone
else; the numbers say what the file could do:

- ``url-victim``: ``lcm_buses.default.lcm_url: file://VICTIM?mode=w`` in a
  scenario, run by ``exo-drake hardware --scenario S --duration 1`` and by
  ``exo-drake sim-hardware --scenario S --duration 0.05`` (with
  ``--insecure`` where the code has authenticated messages, so that the
  file is what stops them): the size of VICTIM (a file of 1000 bytes
  beside the scenario) afterwards;
- ``billion-laughs``: a 325-byte YAML whose aliases expand to 9^9 items in
  the float field ``duration``, run by ``exo-drake simulate --scenario``:
  the command's peak resident memory (its own VmHWM-like ``ru_maxrss`` from
  ``wait4``, under an 8 GB address-space limit for the machine's sake)
  minus that of the same command on a file with ``duration: "ten"`` (the
  interpreter and the imports), and the number of lines of its error;
- ``gait-file``: ``person.gait_file`` naming a file that is not a gait
  design (a YAML list): the error's line count, whether it is a traceback;
- ``path-escape``: ``person.gait_file`` (and ``params_file``) naming files
  outside the scenario's folder and the project's ``models/``
  (``/etc/hostname`` and a copy of the gait design in another folder):
  whether the command read them (it fails later on /etc/hostname; the
  copy is a valid design, so the run starts);
- ``meshcat``: ``exo-drake simulate --meshcat`` (0.5 s): the addresses
  its Meshcat server listens on (``ss -ltnp`` of that process).

Errors count as one line when the command's stderr is one line.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import resource
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from cases import run_cases
from cli_module import CLI

ROOT = Path(__file__).resolve().parent.parent
ATTACKS = ("url-victim", "billion-laughs", "gait-file", "path-escape",
           "meshcat")
AS_LIMIT = 8 * 2 ** 30


# the code under test authenticates its messages: no key, no start
INSECURE = (["--insecure"] if importlib.util.find_spec(
    "exo_drake.hardware.auth") is not None else [])

def _limit() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (AS_LIMIT, AS_LIMIT))


def _run(args, cwd: Path, timeout=900, env=None):
    """(returncode, stdout, stderr, peak RSS in MB) of ``exo-drake ARGS``."""
    p = subprocess.Popen([sys.executable, "-m", CLI, *args],
                         cwd=cwd, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, preexec_fn=_limit,
                         env={**os.environ, **(env or {})})
    try:
        out, err = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        p.kill()
        out, err = p.communicate()
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return p.returncode, out.decode(errors="replace"), \
        err.decode(errors="replace"), ru.ru_maxrss / 1024


def _peak_run(args, cwd: Path):
    """Like :func:`_run`, peak RSS of that child alone (``wait4``)."""
    p = subprocess.Popen([sys.executable, "-m", CLI, *args],
                         cwd=cwd, stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, preexec_fn=_limit)
    err = p.stderr.read()
    _, status, ru = os.wait4(p.pid, 0)
    p.returncode = os.waitstatus_to_exitcode(status)
    return p.returncode, err.decode(errors="replace"), ru.ru_maxrss / 1024


def _lines(text: str) -> int:
    return len([ln for ln in text.strip().splitlines() if ln.strip()])


def url_victim(tmp: Path) -> dict:
    res = {}
    for cmd, extra in (("hardware", ["--duration", "1"]),
                       ("sim-hardware", ["--duration", "0.05"])):
        victim = tmp / f"victim-{cmd}.txt"
        victim.write_text("x" * 999 + "\n")
        sc = tmp / f"scenario-{cmd}.yaml"
        sc.write_text(f"lcm_buses:\n  default:\n    lcm_url: "
                      f"\"file://{victim}?mode=w\"\n")
        rc, out, err, _ = _run([cmd, "--scenario", str(sc), *INSECURE,
                                *extra], tmp)
        res[cmd] = {"victim_bytes_after": victim.stat().st_size
                    if victim.exists() else None, "returncode": rc,
                    "stderr": err.strip()[-300:]}
    return res


LAUGHS = """duration: [&a [lol,lol,lol,lol,lol,lol,lol,lol,lol],
  &b [*a,*a,*a,*a,*a,*a,*a,*a,*a], &c [*b,*b,*b,*b,*b,*b,*b,*b,*b],
  &d [*c,*c,*c,*c,*c,*c,*c,*c,*c], &e [*d,*d,*d,*d,*d,*d,*d,*d,*d],
  &f [*e,*e,*e,*e,*e,*e,*e,*e,*e], &g [*f,*f,*f,*f,*f,*f,*f,*f,*f],
  &h [*g,*g,*g,*g,*g,*g,*g,*g,*g], &i [*h,*h,*h,*h,*h,*h,*h,*h,*h]]
"""


def billion_laughs(tmp: Path) -> dict:
    bad = tmp / "laughs.yaml"
    bad.write_text(LAUGHS)
    ref = tmp / "ten.yaml"
    ref.write_text('duration: "ten"\n')
    rc0, err0, peak0 = _peak_run(["simulate", "--scenario", str(ref),
                                  "--out", str(tmp / "r0")], tmp)
    t0 = time.perf_counter()
    rc, err, peak = _peak_run(["simulate", "--scenario", str(bad),
                               "--out", str(tmp / "r1")], tmp)
    return {"file_bytes": len(LAUGHS.encode()), "returncode": rc,
            "seconds": round(time.perf_counter() - t0, 1),
            "peak_mb": round(peak), "reference_peak_mb": round(peak0),
            "extra_mb": round(peak - peak0), "error_lines": _lines(err),
            "error_chars": len(err.strip()),
            "error_head": err.strip()[:300],
            "reference_error": err0.strip()[:300]}


def gait_file(tmp: Path) -> dict:
    g = tmp / "gait.yaml"
    g.write_text("- 1\n- 2\n")
    sc = tmp / "scenario.yaml"
    sc.write_text(f"person:\n  gait_file: {g}\n")
    rc, out, err, _ = _run(["simulate", "--scenario", str(sc), "--duration",
                            "0.05", "--out", str(tmp / "run")], tmp)
    return {"returncode": rc, "error_lines": _lines(err),
            "traceback": "Traceback" in err, "error_tail": err.strip()[-300:]}


def path_escape(tmp: Path) -> dict:
    mine, other = tmp / "mine", tmp / "elsewhere"
    mine.mkdir()
    other.mkdir()
    shutil.copy(ROOT / "models" / "gait_reference.yaml", other / "gait.yaml")
    res = {}
    for name, target in (("etc_hostname", Path("/etc/hostname")),
                         ("outside_copy", other / "gait.yaml")):
        sc = mine / f"{name}.yaml"
        sc.write_text(f"person:\n  gait_file: {target}\n")
        before = target.stat().st_atime_ns
        rc, out, err, _ = _run(["simulate", "--scenario", str(sc),
                                "--duration", "0.05", "--out",
                                str(tmp / f"run-{name}")], tmp)
        refused = "gait_file" in err and ("outside" in err or "not under"
                                          in err)
        res[name] = {"returncode": rc, "refused": refused,
                     "ran": (tmp / f"run-{name}" / "metrics.json").is_file(),
                     "error": err.strip()[-200:]}
        del before
    return res


def meshcat(tmp: Path) -> dict:
    p = subprocess.Popen([sys.executable, "-m", CLI, "simulate",
                          "--meshcat", "--duration", "3", "--out",
                          str(tmp / "run")], cwd=tmp, stdout=subprocess.PIPE,
                         stderr=subprocess.STDOUT, preexec_fn=_limit)
    listening = []
    end = time.monotonic() + 600
    while time.monotonic() < end and p.poll() is None:
        ss = subprocess.run(["ss", "-ltnpH"], capture_output=True,
                            text=True).stdout
        listening = sorted({ln.split()[3] for ln in ss.splitlines()
                            if f"pid={p.pid}," in ln})
        if listening:
            break
        time.sleep(0.5)
    p.send_signal(signal.SIGINT)
    try:
        p.wait(timeout=60)
    except subprocess.TimeoutExpired:
        p.kill()
        p.wait()
    return {"listening": listening,
            "all_interfaces": any(a.startswith(("*:", "0.0.0.0:", "[::]:"))
                                  for a in listening)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("attacks", nargs="*", metavar="ATTACK",
                    help=f"any of {', '.join(ATTACKS)} (default: all)")
    ap.add_argument("--json", metavar="FILE")
    args = ap.parse_args(argv)
    bad = [a for a in args.attacks if a not in ATTACKS]
    if bad:
        ap.error(f"unknown attack {bad[0]!r}")
    fns = {"url-victim": url_victim, "billion-laughs": billion_laughs,
           "gait-file": gait_file, "path-escape": path_escape,
           "meshcat": meshcat}
    run_cases(args.attacks or ATTACKS,
              lambda kind, tmp: {"attack": kind, **fns[kind](tmp)},
              prefix="attack", json_path=args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
