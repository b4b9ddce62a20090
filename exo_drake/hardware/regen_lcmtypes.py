"""Regenerate the LCM types from ``lcmtypes/*.lcm`` with ``lcm-gen``:
Python, C++ and Java::

    python -m exo_drake.hardware.regen_lcmtypes
    python -m exo_drake.hardware.regen_lcmtypes --jar exo_lcm.jar   # lcm-spy

Committed under ``exo_drake/hardware/lcmtypes/`` (``exo_lcm``, ``cpp/``,
``java/``); ``tests/test_hardware_lcmtypes.py`` checks regeneration is byte
for byte (the ``lcm`` pip package's lcm-gen).
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[2]
LCM_SOURCE_DIR = REPO_ROOT / "lcmtypes"
# The .lcm files, in the order lcm-gen receives them (it writes the imports
# of the generated __init__.py in this order).
LCM_FILES = ("exo_status.lcm", "exo_command.lcm", "x2_robot_status.lcm",
             "exo_diagnostics.lcm", "exo_ready.lcm")
PACKAGE = "exo_lcm"
COMMITTED_DIR = Path(__file__).resolve().parent / "lcmtypes"
LANGUAGES = {"python": ("--python", "--ppath", "", ".py"),
             "cpp": ("--cpp", "--cpp-hpath", "cpp", ".hpp"),
             "java": ("--java", "--jpath", "java", ".java")}


def find_lcm_gen() -> Path | None:
    """The lcm-gen executable of the ``lcm`` pip package, else on PATH."""
    candidates = []
    try:
        # the pip wheel ships bin/lcm-gen next to the module; optional
        # here: without it, lcm-gen on PATH serves
        import lcm  # noqa: PLC0415
        candidates.append(Path(lcm.__file__).resolve().parent.parent
                          / "bin" / "lcm-gen")
    except ImportError:
        pass
    candidates.append(Path(sys.executable).parent / "lcm-gen")
    which = shutil.which("lcm-gen")
    if which:
        candidates.append(Path(which))
    for c in candidates:
        if c.is_file():
            return c
    return None


def regen(out_dir: str | Path = COMMITTED_DIR,
          languages=tuple(LANGUAGES)) -> list[Path]:
    """Generate, for each language, ``out_dir/[cpp|java/]exo_lcm/*``.

    Generation happens in a fresh temporary directory (lcm-gen merges into
    an existing ``__init__.py``, which would make the output depend on what
    was there) and the files are then copied over. Returns the written
    paths. Raises ``FileNotFoundError`` if lcm-gen is missing and
    ``subprocess.CalledProcessError`` if it fails.
    """
    lcm_gen = find_lcm_gen()
    if lcm_gen is None:
        raise FileNotFoundError(
            "lcm-gen not found: install the `lcm` pip package "
            "(or the Debian package liblcm-bin)")
    sources = [LCM_SOURCE_DIR / f for f in LCM_FILES]
    for s in sources:
        if not s.is_file():
            raise FileNotFoundError(f"LCM source {s} does not exist")
    written = []
    for lang in languages:
        flag, path_flag, sub, ext = LANGUAGES[lang]
        out_pkg = Path(out_dir) / sub / PACKAGE
        with tempfile.TemporaryDirectory() as tmp:
            subprocess.run([str(lcm_gen), flag, path_flag, tmp,
                            *map(str, sources)], check=True,
                           capture_output=True, text=True)
            out_pkg.mkdir(parents=True, exist_ok=True)
            for f in sorted((Path(tmp) / PACKAGE).glob("*" + ext)):
                dest = out_pkg / f.name
                shutil.copyfile(f, dest)
                written.append(dest)
    return written


def lcm_jar() -> Path | None:
    """``lcm.jar`` of the ``lcm`` pip package (share/java), if present."""
    try:
        import lcm  # noqa: PLC0415 -- optional, as in find_lcm_gen
    except ImportError:
        return None
    jar = (Path(lcm.__file__).resolve().parent.parent / "share" / "java"
           / "lcm.jar")
    return jar if jar.is_file() else None


def build_jar(out: str | Path, work: str | Path) -> Path:
    """Compile the committed Java types against ``lcm.jar`` into the jar
    ``out`` (for lcm-spy: ``CLASSPATH=out`` ``lcm-spy``). Needs javac and
    jar; raises FileNotFoundError naming what is missing."""
    javac, jar_tool, lcm = shutil.which("javac"), shutil.which("jar"), lcm_jar()
    for name, found in (("javac", javac), ("jar", jar_tool), ("lcm.jar", lcm)):
        if not found:
            raise FileNotFoundError(f"{name} not found (a JDK and the `lcm` "
                                    "pip package are needed for lcm-spy)")
    sources = sorted((COMMITTED_DIR / "java" / PACKAGE).glob("*.java"))
    classes = Path(work) / "classes"
    classes.mkdir(parents=True, exist_ok=True)
    subprocess.run([javac, "-cp", str(lcm), "-d", str(classes),
                    *map(str, sources)], check=True, capture_output=True,
                   text=True)
    subprocess.run([jar_tool, "cf", str(out), "-C", str(classes), "."],
                   check=True, capture_output=True, text=True)
    return Path(out)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--jar"] and len(argv) == 2:
        with tempfile.TemporaryDirectory() as tmp:
            print(build_jar(argv[1], tmp))
        return 0
    if argv:
        print("usage: python -m exo_drake.hardware.regen_lcmtypes [--jar OUT.jar]")
        return 2
    for p in regen(COMMITTED_DIR):
        print(p)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
