"""One run per folder (exo_drake/runs/run_folder.py) and one-line errors for bad
run folders, config files and overrides, a full disk and Ctrl-C at start-up
(`exo-drake simulate`, `sim-hardware --lockstep`)."""

import errno
import json
import os
import subprocess
import sys

import numpy as np
import pytest

import exo_drake.runs.simulation as simulation
from exo_drake.cli.main import main
from exo_drake.cli import sim_hardware
from exo_drake.runs.run_folder import (LOCK_NAME, RunFolder, RunFolderError,
                                       atomic_output, fresh_default_folder,
                                       is_complete, mark_complete, save_npz,
                                       write_text)


def test_claim_creates_locks_and_releases(tmp_path):
    d = tmp_path / "a" / "run"
    with RunFolder(d) as f:
        assert f.path == d and d.is_dir()
        assert (d / LOCK_NAME).read_text() == f"{os.getpid()}\n"
        # a second run on the same folder while the first writes: refused
        with pytest.raises(RunFolderError, match=r"another run \(pid \d+\) is "
                           "writing it"):
            RunFolder(d).claim()
    assert not (d / LOCK_NAME).exists()
    RunFolder(d).claim().release()   # free again


def test_stale_lock_of_a_dead_run_is_taken_over(tmp_path):
    # a run killed with SIGKILL leaves its lock file; the kernel dropped
    # its flock, so the folder is free
    tmp_path.joinpath(LOCK_NAME).write_text("12345\n")
    RunFolder(tmp_path).claim().release()


def test_folder_with_a_run_refused_unless_overwrite(tmp_path):
    for f in ("scenario.yaml", "log.npz", "metrics.json"):
        (tmp_path / f).write_text("x")
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(RunFolderError, match=r"already holds a run "
                       r"\(scenario.yaml, log.npz, metrics.json\); "
                       "--overwrite replaces it"):
        RunFolder(tmp_path).claim()
    assert (tmp_path / "log.npz").exists()           # nothing removed
    RunFolder(tmp_path, overwrite=True).claim().release()
    # exactly the run's files are gone, nothing else
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]


@pytest.mark.parametrize("make, needle", [
    (lambda p: p / "file.txt", "exists and is not a folder"),
    (lambda p: p / "file.txt" / "run", "cannot create the folder"),
    (lambda p: "/proc/exo_drake_run", "cannot create the folder"),
])
def test_unusable_folders_named(tmp_path, make, needle):
    (tmp_path / "file.txt").write_text("x")
    target = make(tmp_path)
    with pytest.raises(RunFolderError, match=needle) as e:
        RunFolder(target).claim()
    assert str(target) in str(e.value) and "\n" not in str(e.value)


def test_full_disk_names_the_file_and_leaves_no_partial(tmp_path, monkeypatch):
    def full(*a, **k):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    monkeypatch.setattr(np, "savez", full)
    with pytest.raises(RunFolderError, match="log.npz: cannot write "
                       r"\(No space left on device\)"):
        save_npz(tmp_path / "log.npz", {"t": np.zeros(3)})
    assert list(tmp_path.iterdir()) == []


def test_writes_are_whole_or_absent_and_runs_marked_complete(tmp_path):
    write_text(tmp_path / "metrics.json", '{"a": 1}')
    save_npz(tmp_path / "log.npz", {"t": np.arange(3.0)})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["log.npz",
                                                          "metrics.json"]
    assert not is_complete(tmp_path)                  # not marked yet
    mark_complete(tmp_path, ["metrics.json", "log.npz"])
    assert is_complete(tmp_path)
    # a file changed behind the marker's back: no longer complete
    (tmp_path / "metrics.json").write_text('{"a": 12}')
    assert not is_complete(tmp_path)
    (tmp_path / "complete.json").write_text("{")      # unreadable marker
    assert not is_complete(tmp_path)
    with pytest.raises(RunFolderError, match="missing, the run is not"):
        mark_complete(tmp_path, ["exo.lcmlog"])
    # an error inside the write leaves the old file and no temporary one
    with pytest.raises(ValueError):
        with atomic_output(tmp_path / "metrics.json") as tmp:
            tmp.write_text("half")
            raise ValueError("stop")
    assert (tmp_path / "metrics.json").read_text() == '{"a": 12}'
    assert not list(tmp_path.glob(".*partial"))


# A real write error: a file-size limit (RLIMIT_FSIZE) makes write() fail
# with EFBIG past N bytes, as a full disk fails with ENOSPC, in a child
# process (the limit is per process).
_LIMITED = """
import resource, signal, sys
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
resource.setrlimit(resource.RLIMIT_FSIZE, ({n}, {n}))
sys.argv = ["exo-drake", *{argv!r}]
from exo_drake.cli.main import main
sys.exit(main())
"""


def _limited(tmp_path, n: int, argv) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c",
                           _LIMITED.format(n=n, argv=list(argv))],
                          capture_output=True, text=True, cwd=tmp_path)


@pytest.mark.parametrize("command, limit, failing", [
    (["simulate"], 20_000, "log.npz"),                 # the log (~30 kB)
    (["sim-hardware", "--lockstep"], 4_000, "exo.lcmlog"),
])
def test_a_run_that_cannot_write_is_never_marked_complete(
        tmp_path, command, limit, failing):
    out = tmp_path / "run"
    p = _limited(tmp_path, limit, [*command, "--duration", "0.2", "--out",
                                   str(out)])
    assert p.returncode != 0
    msg = _one_line_error(p.stderr.strip())
    assert f"{out / failing}: cannot write (File too large)" in msg, msg
    # nothing truncated, nothing temporary, not complete
    assert not is_complete(out)
    assert not list(out.glob(".*partial")) and not list(out.glob("*partial*"))
    assert sorted(f.name for f in out.iterdir()
                  if not f.name.startswith(".")) == ["scenario.yaml"]


def test_default_folder_names_never_collide(tmp_path):
    base = tmp_path / "20250101-000000-wecc-transparent"
    assert fresh_default_folder(base) == base
    base.mkdir()
    assert fresh_default_folder(base).name == base.name + "-2"


# -- the commands -----------------------------------------------------------
def _one_line_error(capsys_or_exc) -> str:
    msg = str(capsys_or_exc)
    assert "\n" not in msg.strip() and "Traceback" not in msg, msg
    return msg


@pytest.mark.parametrize("files, argv, needle", [
    ({"bad.yaml": "duration: [1, 2\n"}, ["--scenario", "bad.yaml"],
     "scenario file bad.yaml: YAML syntax error at line 2, column 1"),
    ({"ten.yaml": 'duration: "ten"\n'}, ["--scenario", "ten.yaml"],
     "scenario file ten.yaml: duration: cannot read 'ten'"),
    ({}, ["--set", "duration=ten"],
     "override 'duration=ten': duration: cannot read 'ten'"),
    ({}, ["--set", "durationx=3"], "durationx"),
    ({}, ["--duration", "-1"], "duration: must be in (0, 3600] s"),
    ({"x": "file"}, ["--out", "x"], "x: exists and is not a folder"),
    ({}, ["--out", "/proc/exo_drake_run"],
     "/proc/exo_drake_run: cannot create the folder"),
])
def test_simulate_config_and_folder_errors_are_one_line(
        tmp_path, monkeypatch, files, argv, needle):
    monkeypatch.chdir(tmp_path)
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    short = [] if any("duration" in a for a in argv) else ["--duration", "0.01"]
    with pytest.raises(SystemExit) as e:
        main(["simulate", *short, *argv])
    msg = _one_line_error(e.value)
    assert msg.startswith("exo-drake simulate: error: ") and needle in msg, msg


def test_simulate_twice_into_one_folder(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["simulate", "--duration", "0.03", "--out", str(out)]) == 0
    first = (out / "metrics.json").read_text()
    with pytest.raises(SystemExit) as e:
        main(["simulate", "--duration", "0.06", "--out", str(out)])
    assert "already holds a run" in _one_line_error(e.value)
    assert (out / "metrics.json").read_text() == first   # nothing mixed
    assert main(["simulate", "--duration", "0.06", "--out", str(out),
                 "--overwrite"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["duration_s"] == pytest.approx(0.06)
    assert "duration: 0.06" in (out / "scenario.yaml").read_text()


def test_full_disk_during_simulate_is_one_line(tmp_path, monkeypatch):
    def full(*a, **k):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    monkeypatch.setattr(np, "savez", full)
    with pytest.raises(SystemExit) as e:
        main(["simulate", "--duration", "0.03", "--out", str(tmp_path / "r")])
    msg = _one_line_error(e.value)
    assert "log.npz: cannot write (No space left on device)" in msg


def test_ctrl_c_during_start_up(monkeypatch, capsys, tmp_path):
    def interrupted(*a, **k):
        raise KeyboardInterrupt
    monkeypatch.setattr(simulation, "build_simulation", interrupted)
    assert main(["simulate", "--out", str(tmp_path / "r")]) == 130
    assert capsys.readouterr().err.strip() == "exo-drake simulate: interrupted"
    assert not (tmp_path / "r" / LOCK_NAME).exists()   # the lock released


def test_lockstep_passes_timeout_and_limits(monkeypatch, tmp_path):
    seen = {}

    def fake(scenario, **kw):
        seen.update(kw)
        raise KeyboardInterrupt
    monkeypatch.setattr(sim_hardware, "run_lockstep", fake)
    assert main(["sim-hardware", "--lockstep", "--timeout", "0.5",
                 "--no-robot-limits", "--out", str(tmp_path / "r")]) == 130
    assert seen["robot_timeout"] == 0.5 and seen["robot_limits"] is False
