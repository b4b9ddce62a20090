"""The numba cache directory follows the package's sources
(exo_drake/dynamics/jit.py): numba keys a cached kernel only by its own file, so a
kernel inlining a ``core`` function of another file (the fused WECC tick
inlines the conditioning step) must not load code compiled before that
file changed."""

import shutil
from pathlib import Path

import numba

import exo_drake
from exo_drake.dynamics import jit as _jit


def test_cache_dir_is_keyed_by_the_kernels_sources(tmp_path):
    pkg = Path(exo_drake.__file__).parent
    assert numba.config.CACHE_DIR.endswith(_jit.source_hash())
    copy = tmp_path / "pkg"
    shutil.copytree(pkg, copy, ignore=shutil.ignore_patterns("__pycache__"))
    h0 = _jit.source_hash(copy)
    assert h0 == _jit.source_hash(pkg) and len(h0) == 16
    # One byte in a file other than the kernel's own changes the key.
    f = copy / "control" / "blocks" / "estimate_conditioning.py"
    f.write_text(f.read_text() + "\n")
    assert _jit.source_hash(copy) != h0
    h1 = _jit.source_hash(copy)
    # A module imported by a kernel's module (ports.py: fault bits, port
    # sizes) changes it too; the CLI's commands, which no kernel reaches,
    # do not (editing them keeps the compiled kernels).
    f = copy / "ports.py"
    f.write_text(f.read_text() + "\n")
    assert _jit.source_hash(copy) != h1
    h2 = _jit.source_hash(copy)
    f = copy / "cli" / "simulate.py"
    f.write_text(f.read_text() + "\n")
    assert _jit.source_hash(copy) == h2
    sources = {p.relative_to(copy).as_posix()
               for p in _jit.kernel_sources(copy)}
    assert {"dynamics/jit.py", "control/blocks/qp_problem.py",
            "control/fused/wecc.py", "config/params.py", "ports.py"} <= sources
    assert "cli/main.py" not in sources
    assert "runs/simulation.py" not in sources

