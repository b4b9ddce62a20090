"""The numba cache directory follows the package's sources
(exo_drake/_jit.py): numba keys a cached kernel only by its own file, so a
kernel inlining a ``core`` function of another file (the fused WECC tick
inlines the conditioning step) must not load code compiled before that
file changed."""

import shutil
from pathlib import Path

import numba

import exo_drake
from exo_drake import _jit


def test_cache_dir_is_keyed_by_every_source_file(tmp_path):
    pkg = Path(exo_drake.__file__).parent
    assert numba.config.CACHE_DIR.endswith(_jit.source_hash())
    copy = tmp_path / "pkg"
    shutil.copytree(pkg, copy, ignore=shutil.ignore_patterns("__pycache__"))
    h0 = _jit.source_hash(copy)
    assert h0 == _jit.source_hash(pkg) and len(h0) == 16
    # One byte in a file other than the kernel's own changes the key.
    f = copy / "control" / "estimate_conditioning.py"
    f.write_text(f.read_text() + "\n")
    assert _jit.source_hash(copy) != h0
