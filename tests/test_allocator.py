"""The allocator a walk runs on (runs/allocator.py): ``$EXO_DRAKE_MALLOC``
checked, tcmalloc preloaded once by a process that starts itself again and
by a local cluster's workers, the system's where asked for, the parent's
environment left as it was. The cases that need tcmalloc itself are
skipped where Debian's ``libtcmalloc-minimal4`` is missing (``.ci/run``
installs it)."""

import os
import subprocess
import sys

import pytest

from exo_drake.cli import main as cli_main
from exo_drake.runs import allocator
from exo_drake.runs.cluster import dask_client

TCMALLOC = allocator.find_tcmalloc()
needs_tcmalloc = pytest.mark.skipif(
    TCMALLOC is None or not sys.platform.startswith("linux"),
    reason="libtcmalloc-minimal4 not installed")

# a child that starts itself again on the allocator and reports what it
# runs on, and how many times it ran (the second run returns at the mark)
_CHILD = """
import sys
from exo_drake.runs import allocator
print("run", flush=True)
allocator.reexec_with_allocator()
print(allocator.in_use(), flush=True)
"""


def _env(**kw) -> dict:
    env = {k: v for k, v in os.environ.items()
           if k not in ("LD_PRELOAD", allocator.REEXEC_MARK,
                        allocator.MALLOC_ENV)}
    env.update(kw)
    return env


def _child(**kw) -> list[str]:
    p = subprocess.run([sys.executable, "-c", _CHILD], env=_env(**kw),
                       capture_output=True, text=True, timeout=60,
                       check=True)
    return p.stdout.split()


def test_the_choice_is_checked_with_one_line_naming_the_variable():
    assert allocator.requested("") == "auto"
    assert allocator.requested("system") == "system"
    with pytest.raises(allocator.AllocatorError) as e:
        allocator.requested("jemalloc")
    assert str(e.value) == ("$EXO_DRAKE_MALLOC='jemalloc': must be one of "
                            "auto, tcmalloc, system")
    assert allocator.preload_path("system") is None
    assert allocator.preload_environ("system") == {}


def test_a_missing_library_is_an_error_only_when_asked_for(monkeypatch):
    monkeypatch.setattr(allocator, "find_tcmalloc", lambda: None)
    if sys.platform.startswith("linux"):
        assert allocator.preload_path("auto") is None
    with pytest.raises(allocator.AllocatorError, match="tcmalloc"):
        allocator.preload_path("tcmalloc")


def test_the_preload_goes_first_and_once():
    env = {"LD_PRELOAD": "/x/libother.so /lib/t.so"}
    assert allocator.with_preload(env, "/lib/t.so")["LD_PRELOAD"] == \
        "/lib/t.so /x/libother.so"
    assert allocator.with_preload({}, "/lib/t.so")["LD_PRELOAD"] == \
        "/lib/t.so"
    assert env == {"LD_PRELOAD": "/x/libother.so /lib/t.so"}   # a copy


@needs_tcmalloc
def test_a_process_starts_itself_again_on_tcmalloc_once():
    # auto and tcmalloc: two runs of the script (the second on tcmalloc),
    # never a third
    assert _child() == ["run", "run", "tcmalloc"]
    assert _child(EXO_DRAKE_MALLOC="tcmalloc") == ["run", "run", "tcmalloc"]
    # the system's: no second start
    assert _child(EXO_DRAKE_MALLOC="system") == ["run", "system"]
    # already on it: none either
    assert _child(LD_PRELOAD=TCMALLOC) == ["run", "tcmalloc"]


def test_only_the_walking_commands_of_the_process_own_line_start_again(
        monkeypatch):
    calls = []

    class Started(Exception):
        pass

    def fake():
        calls.append(1)
        raise Started

    monkeypatch.setattr(cli_main.allocator, "reexec_with_allocator", fake)
    # a caller's main(argv): never replaced
    assert cli_main.main(["kernels", "status"]) == 0
    monkeypatch.setattr(sys, "argv", ["exo-drake", "kernels", "status"])
    assert cli_main.main() == 0
    assert calls == []
    monkeypatch.setattr(sys, "argv", ["exo-drake", "simulate",
                                      "--duration", "0.1"])
    with pytest.raises(Started):
        cli_main.main()
    assert calls == [1]
    assert {"simulate", "experiment", "sweep", "tune", "bench"} <= \
        cli_main.ON_TCMALLOC <= set(cli_main.SUBCOMMANDS)


def test_a_bad_choice_stops_a_walking_command_with_one_line(monkeypatch):
    monkeypatch.setenv("EXO_DRAKE_MALLOC", "fast")
    monkeypatch.delenv(allocator.REEXEC_MARK, raising=False)
    monkeypatch.setattr(sys, "argv", ["exo-drake", "simulate"])
    with pytest.raises(SystemExit) as e:
        cli_main.main()
    assert str(e.value) == ("exo-drake simulate: error: $EXO_DRAKE_MALLOC="
                            "'fast': must be one of auto, tcmalloc, system")


@needs_tcmalloc
@pytest.mark.parametrize("choice, expected", [("auto", "tcmalloc"),
                                              ("system", "system")])
def test_a_local_clusters_workers_run_on_the_chosen_allocator(
        tmp_path, monkeypatch, choice, expected):
    monkeypatch.setenv("EXO_DRAKE_MALLOC", choice)
    monkeypatch.setenv("EXO_DRAKE_KERNELS", "jit")   # no ahead-of-time build
    monkeypatch.delenv("LD_PRELOAD", raising=False)  # conftest.py's
    before = os.environ.get("LD_PRELOAD")
    with dask_client(jobs=1, log_dir=tmp_path) as client:
        on = set(client.run(allocator.in_use).values())
        # Dask's own variables reach the workers beside it
        trim = set(client.run(os.environ.get,
                              "MALLOC_TRIM_THRESHOLD_").values())
    assert on == {expected}
    assert trim == {"65536"}
    assert os.environ.get("LD_PRELOAD") == before   # this process's as it was
