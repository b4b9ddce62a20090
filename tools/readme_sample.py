"""The README's sample output, generated: run the commands the README shows
and check (or rewrite) what it says they print.

    python tools/readme_sample.py            # check; exit 1 and list the drift
    python tools/readme_sample.py --write    # rewrite the README from the runs

What is generated (everything else in the README is prose):

* the block after "What `exo-drake simulate` printed": the output of
  ``exo-drake simulate -q`` (the default 10 s WECC transparency walk) but
  its last line (the run folder's name, which has the date); the real-time
  factor on its first line is measured, so a check compares it as a number
  only;
* the sentence after it that counts the ticks at the torque limit ("All N
  ticks at 80 Nm");
* the suite's sizes: "The whole suite (N tests)" and "(N tests, ...), the
  quick run" from ``pytest --collect-only``.

``tests/test_readme.py`` runs the check.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
SIMULATE_INTRO = "What `exo-drake simulate` printed"
RTF = re.compile(r"at \d+(\.\d+)?x real time")
SUITE = re.compile(r"The whole suite \((\d+) tests\)")
QUICK = re.compile(r"\((\d+) tests, ([^)]*)\), the quick run")
TICKS_PROSE = re.compile(r"All (\d+) ticks at (\d+) Nm")
TICKS_TABLE = re.compile(r"\((\d+) ticks at the limit")


def _run(args: list[str], **kw) -> str:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    r = subprocess.run(args, cwd=ROOT, env=env, capture_output=True,
                       text=True, **kw)
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(args)} failed ({r.returncode}):\n"
                           f"{r.stdout}\n{r.stderr}")
    return r.stdout


def simulate_output() -> str:
    """What ``exo-drake simulate -q`` prints, without its run-folder line."""
    with tempfile.TemporaryDirectory() as tmp:
        out = _run([sys.executable, "-m", "exo_drake.cli.main", "simulate",
                    "-q", "--out", str(Path(tmp) / "run")])
    lines = [ln for ln in out.rstrip("\n").split("\n")
             if not ln.startswith("run folder:")]
    return "\n".join(lines)


def collected(*marker: str) -> int:
    """How many tests ``pytest --collect-only`` finds (``-m`` marker)."""
    args = [sys.executable, "-m", "pytest", "--collect-only", "-q", "-p",
            "no:cacheprovider"]
    if marker:
        args += ["-m", marker[0]]
    out = _run(args)
    m = re.search(r"(\d+)(?:/\d+)? tests? (?:collected|selected)", out)
    if m is None:
        raise RuntimeError(f"no test count in pytest's output:\n{out[-500:]}")
    return int(m.group(1))


def _simulate_block(text: str) -> tuple[int, int]:
    """(start, end) of the code block's body after SIMULATE_INTRO."""
    i = text.index(SIMULATE_INTRO)
    start = text.index("```\n", i) + 4
    end = text.index("```", start)
    return start, end


def drift(text: str, sim: str, n_all: int, n_quick: int) -> list[str]:
    """What the README says and the commands do not print."""
    out = []
    s, e = _simulate_block(text)
    shown = text[s:e].rstrip("\n")
    if RTF.sub("at <rtf>x real time", shown) != RTF.sub("at <rtf>x real time",
                                                        sim):
        out.append("simulate's output differs from the README's block:\n"
                   f"--- README\n{shown}\n--- exo-drake simulate\n{sim}")
    m = TICKS_TABLE.search(sim)
    p = TICKS_PROSE.search(text)
    if m and p and p.group(1) != m.group(1):
        out.append(f"README says 'All {p.group(1)} ticks at {p.group(2)} Nm', "
                   f"simulate prints {m.group(1)} ticks at the limit")
    m = SUITE.search(text)
    if not m or int(m.group(1)) != n_all:
        out.append(f"README: whole suite {m.group(1) if m else '?'} tests, "
                   f"pytest collects {n_all}")
    m = QUICK.search(text)
    if not m or int(m.group(1)) != n_quick:
        out.append(f"README: quick run {m.group(1) if m else '?'} tests, "
                   f"pytest -m 'not slow' collects {n_quick}")
    return out


def rewrite(text: str, sim: str, n_all: int, n_quick: int) -> str:
    """The README with the generated parts replaced (module doc)."""
    s, e = _simulate_block(text)
    text = text[:s] + sim + "\n" + text[e:]
    m = TICKS_TABLE.search(sim)
    if m:
        text = TICKS_PROSE.sub(lambda p: f"All {m.group(1)} ticks at "
                               f"{p.group(2)} Nm", text, count=1)
    text = SUITE.sub(f"The whole suite ({n_all} tests)", text, count=1)
    return QUICK.sub(lambda q: f"({n_quick} tests, {q.group(2)}), the quick "
                     "run", text, count=1)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--write", action="store_true",
                    help="rewrite README.md from the runs (default: check)")
    args = ap.parse_args(argv)
    text = README.read_text()
    sim = simulate_output()
    n_all, n_quick = collected(), collected("not slow")
    if args.write:
        README.write_text(rewrite(text, sim, n_all, n_quick))
        print(f"README.md rewritten: simulate's block, {n_all} tests, "
              f"{n_quick} in the quick run")
        return 0
    problems = drift(text, sim, n_all, n_quick)
    for p in problems:
        print(p)
    return 1 if problems else 0


if __name__ == "__main__":
    raise SystemExit(main())
