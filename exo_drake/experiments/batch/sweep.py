"""``exo-drake sweep``: trials over a grid or a random sample of scenario and
exo-parameter fields, on Dask (:mod:`exo_drake.runs.cluster`).

A field is a ``--set`` key of the scenario or ``params.`` and a key of the
parameter file; every value becomes a ``--set``-style override checked by
the same loaders (``params.`` ones written to the point's ``params.yaml``).
Specs ``--grid FIELD=LO:HI:N``, ``--grid FIELD=V1,V2,...`` (``A+B`` links
fields), ``--random FIELD=LO:HI``; trial ``k`` of every point has the same
seed (common random numbers). Folder ``OUT/sweep.json`` and
``OUT/points/<field=value,...>/seed<k>/``; resumable per trial
(docs/sweeps.md).
"""

from __future__ import annotations

import dataclasses as dc
import itertools
import json
import math
import re
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from pydrake.common.yaml import yaml_dump_typed

from exo_drake.runs.cluster import dask_client, run_tasks
from exo_drake.experiments.protocol.options import DEFAULT_NOISE_NM
from exo_drake.experiments.protocol.experiment import trial_seed
from exo_drake.runs.workers import cap_jobs
from exo_drake.experiments.batch.sweep_report import write_sweep_report
from exo_drake.config.params import (ExoParams, ParamError, load_params,
                                     validate)
from exo_drake.config.yaml_io import load_typed_yaml, safe_load
from exo_drake.runs.run_folder import resume_state, write_text
from exo_drake.runs.simulation import run_simulation
from exo_drake.config import checker
from exo_drake.config.checker import Table, rule
from exo_drake.config.scenario import (DEFAULT_SCENARIO_FILE, ScenarioError,
                                       _override_to_yaml, load_scenario,
                                       fields_clash, scenario_to_yaml)

PARAMS_PREFIX = "params."
MAX_POINTS = 10000
DEFINITION = "sweep.json"
RANGE_FORM = "FIELD=LO:HI:N (N >= 2 values) or FIELD=V1,V2,..."
LINK = "+"   # --grid a+b=...: both fields take each value together
RANDOM_FORM = "FIELD=LO:HI (LO < HI, numbers)"
# fields a flag of the sweep sets; swept only through that flag
RESERVED = {"duration": "--duration", "seed": "--seeds/--seed",
            "params_file": "params.FIELD"}


class SweepError(ValueError):
    """A bad sweep option; the message names the flag or field and the
    allowed form."""


@dc.dataclass
class Axis:
    """One swept field and its values (as override text)."""

    field: str
    values: tuple[str, ...]
    kind: str  # "grid" | "random"


@dc.dataclass
class SweepConfig:
    """Options of :func:`plan_sweep`; field = ``exo-drake sweep`` flag."""

    grid: tuple[str, ...] = ()
    random: tuple[str, ...] = ()
    samples: int | None = None
    seed: int = 0
    seeds: int = 1
    overrides: tuple[str, ...] = ()
    controller: str | None = None
    mode: str | None = None
    duration: float = 10.0
    noise: float = DEFAULT_NOISE_NM
    scenario_file: str | None = None
    jobs: int | None = None
    scheduler: str | None = None
    progress: bool = True
    command: str = ""
    protocol: str | None = None   # "transparency" | "haptic": the paper's
    subjects: int = 1             # protocol at every point, on N subjects
                                  # (exo_drake.experiments.batch.protocol_sweep)

    def validate(self) -> "SweepConfig":
        """``self``, or :class:`SweepError` naming the flag of the first bad
        option (:data:`SWEEP_TABLE`; the grid and the random fields are
        checked as they are parsed, :func:`axes_of`)."""
        return checker.check(self, SWEEP_TABLE, SweepError)

    def definition(self) -> dict:
        """What makes two sweeps the same (``sweep.json``)."""
        d = dc.asdict(self)
        for k in ("jobs", "scheduler", "progress", "command"):
            d.pop(k)
        if self.protocol is None:      # as before --protocol existed
            d.pop("protocol")
            d.pop("subjects")
        return d


def _flag(flag: str, spec):
    return dc.replace(spec, names=(flag,))


def _set_by_sweep(overrides, config=None) -> str:
    """The one-line error of the first --set item of a field the sweep
    sets itself, or ''."""
    for o in overrides:
        for field, by in (("duration", "--duration"),
                          ("seed", "--seed/--seeds (each trial's own)")):
            if fields_clash(o.partition("=")[0].strip(), field):
                return f"--set {o}: {field} is set by {by}"
    return ""


def _count(lo: int, hi: int):
    return rule(lambda n, c: isinstance(n, int) and not isinstance(n, bool)
                and lo <= n <= hi,
                lambda n, c: f"an integer in {lo}..{hi}, got {n!r}")


SWEEP_TABLE: Table = (
    ("seeds", _flag("--seeds", _count(1, 1000))),
    ("duration", _flag("--duration", rule(
        lambda d, c: _is_number(d) and 0 < d <= 3600,
        lambda d, c: f"in (0, 3600] s, got {d!r}"))),
    ("noise", _flag("--noise", rule(
        lambda x, c: _is_number(x) and 0 <= x <= 10,
        lambda x, c: f"in [0, 10] Nm, got {x!r}"))),
    ("seed", _flag("--seed", rule(
        lambda n, c: isinstance(n, int) and not isinstance(n, bool)
        and 0 <= n < 2 ** 32, lambda n, c: f"an integer in [0, 2^32), got {n!r}"))),
    ("overrides", rule(lambda o, c: not _set_by_sweep(o), _set_by_sweep,
                       whole=True)),
)


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) \
        and math.isfinite(x)


@dc.dataclass
class PointTrial:
    """One trial of one point: a resolved scenario and its run folder."""

    point: str                 # folder name, "field=value,..."
    values: dict               # field -> value (number or text)
    seed_index: int
    scenario: Any              # Scenario (a plain dataclass)
    out_dir: str
    overwrite: bool = False
    finished: bool = False

    @property
    def key(self) -> str:
        return f"{self.point}/seed{self.seed_index}"


def _number(text: str, spec: str, flag: str, form: str) -> float:
    try:
        x = float(text)
    except ValueError:
        x = math.nan
    if not math.isfinite(x):
        raise SweepError(f"{flag} {spec}: {text!r} is not a number; "
                         f"expected {form}")
    return x


def _fmt(x: float) -> str:
    return f"{x:.6g}"


def parse_grid(spec: str) -> Axis:
    """``FIELD=LO:HI:N`` or ``FIELD=V1,V2,...`` -> :class:`Axis`."""
    field, values = _split(spec, "--grid", RANGE_FORM)
    if ":" in values:
        parts = values.split(":")
        if len(parts) != 3:
            raise SweepError(f"--grid {spec}: expected {RANGE_FORM}")
        lo, hi = (_number(p, spec, "--grid", RANGE_FORM) for p in parts[:2])
        try:
            n = int(parts[2])
        except ValueError:
            n = 0
        if n < 2 or n > MAX_POINTS or str(n) != parts[2].strip():
            raise SweepError(f"--grid {spec}: N must be an integer in "
                             f"2..{MAX_POINTS}, got {parts[2]!r}; expected "
                             f"{RANGE_FORM}")
        if not lo < hi:
            raise SweepError(f"--grid {spec}: LO must be < HI; expected "
                             f"{RANGE_FORM}")
        vals = tuple(_fmt(v) for v in np.linspace(lo, hi, n))
    else:
        vals = tuple(v.strip() for v in values.split(","))
        if any(v == "" for v in vals):
            raise SweepError(f"--grid {spec}: an empty value; expected "
                             f"{RANGE_FORM}")
    if len(set(vals)) != len(vals):
        raise SweepError(f"--grid {spec}: repeated values {list(vals)}")
    return Axis(field, vals, "grid")


def parse_random(spec: str) -> tuple[str, float, float]:
    field, values = _split(spec, "--random", RANDOM_FORM)
    parts = values.split(":")
    if len(parts) != 2:
        raise SweepError(f"--random {spec}: expected {RANDOM_FORM}")
    lo, hi = (_number(p, spec, "--random", RANDOM_FORM) for p in parts)
    if not lo < hi:
        raise SweepError(f"--random {spec}: LO must be < HI; expected "
                         f"{RANDOM_FORM}")
    return field, lo, hi


def _split(spec: str, flag: str, form: str) -> tuple[str, str]:
    field, sep, values = spec.partition("=")
    field = field.strip()
    if not sep or not values.strip() or not field or any(
            not k.isidentifier() for f in field.split(LINK)
            for k in f.split(".")):
        raise SweepError(f"{flag} {spec!r}: expected {form}")
    for f in field.split(LINK):
        if f in RESERVED:
            raise SweepError(f"{flag} {spec}: {f} is set by "
                             f"{RESERVED[f]}, not swept")
    return field, values.strip()


def point_overrides(point: Sequence[tuple[str, str]]) -> list[str]:
    """``--set``-style overrides of a point; a linked field
    ``a+b`` (:data:`LINK`) sets every one of its fields to the value."""
    return [f"{f}={v}" for fields, v in point for f in fields.split(LINK)]


def axes_of(config: SweepConfig) -> list[Axis]:
    """The swept axes: each ``--grid``, then the ``--random`` sample as one
    joint axis per field (values of draw i in position i)."""
    axes = [parse_grid(g) for g in config.grid]
    rnd = [parse_random(r) for r in config.random]
    if rnd and not (isinstance(config.samples, int) and
                    1 <= config.samples <= MAX_POINTS):
        raise SweepError(f"--samples: an integer in 1..{MAX_POINTS} with "
                         f"--random, got {config.samples!r}")
    if not rnd and config.samples is not None:
        raise SweepError("--samples: only with --random FIELD=LO:HI")
    rng = np.random.default_rng(int(config.seed))
    for field, lo, hi in rnd:
        axes.append(Axis(field, tuple(_fmt(v) for v in rng.uniform(
            lo, hi, config.samples)), "random"))
    if not axes:
        raise SweepError(f"--grid or --random: at least one, e.g. --grid "
                         f"cuffs.thigh.stiffness=1000:20000:6 ({RANGE_FORM})")
    fields = [f for a in axes for f in a.field.split(LINK)]
    dup = {f for i, f in enumerate(fields) for g in fields[:i]
           if fields_clash(f, g)}
    if dup:
        raise SweepError(f"--grid/--random: {sorted(dup)} swept twice")
    fixed = {o.partition("=")[0].strip() for o in config.overrides}
    both = {f for f in fields for k in fixed if fields_clash(f, k)}
    if both:
        raise SweepError(f"--set: {sorted(both)} is also swept")
    for flag, name in (("--controller", "controller"), ("--mode", "mode")):
        if getattr(config, name) and any(fields_clash(name, f) for f in fields):
            raise SweepError(f"{flag}: {name} is also swept")
    n = math.prod(len(a.values) for a in axes if a.kind == "grid") * (
        config.samples or 1)
    if n * config.seeds > MAX_POINTS:
        raise SweepError(f"--grid/--random/--seeds: {n} points x "
                         f"{config.seeds} seeds is more than {MAX_POINTS} "
                         "trials")
    return axes


def _points(axes: Sequence[Axis]) -> list[list[tuple[str, str]]]:
    grid = [[(a.field, v) for v in a.values] for a in axes if a.kind == "grid"]
    rnd = [a for a in axes if a.kind == "random"]
    draws = ([[(a.field, a.values[i]) for a in rnd]
              for i in range(len(rnd[0].values))] if rnd else [[]])
    return [[*g, *d] for g in itertools.product(*grid) for d in draws]


def point_name(point: Sequence[tuple[str, str]]) -> str:
    return ",".join(f"{f}={re.sub(r'[^A-Za-z0-9._+-]', '_', v)}"
                    for f, v in point)


def _value(text: str):
    try:
        v = safe_load(text)
    except ValueError:   # over a bound: not a number
        return text
    return float(v) if isinstance(v, (int, float)) and not isinstance(
        v, bool) else text


def _params_file(base: str, overrides: Sequence[str], out: Path) -> str:
    """The base parameter file with the ``params.`` overrides, checked and
    written to ``out`` (``SweepError`` naming the field)."""
    p = load_params(base or None)
    for o in overrides:
        try:
            text = _override_to_yaml(o[len(PARAMS_PREFIX):])
            p = validate(load_typed_yaml(ExoParams, text=text, defaults=p))
        except (ScenarioError, ValueError, ParamError) as e:
            raise SweepError(f"{o}: {str(e).splitlines()[0]}") from e
    out.parent.mkdir(parents=True, exist_ok=True)
    write_text(out, yaml_dump_typed(p))
    return str(out)


def plan_sweep(config: SweepConfig, out_dir: str | Path, *,
               overwrite: bool = False) -> list[PointTrial]:
    """Every trial of the sweep, marked ``finished`` when its run folder
    already holds it (module doc). ``SweepError`` for a bad spec or value,
    or a folder holding another sweep."""
    config.validate()
    axes = axes_of(config)
    out = Path(out_dir)
    _check_definition(out, config, overwrite)
    fixed = [f"sensors.torque_noise_std={float(config.noise)!r}"]
    fixed += [o for o in config.overrides if not o.startswith(PARAMS_PREFIX)]
    fixed += [f"{k}={v}" for k, v in (("controller", config.controller),
                                      ("mode", config.mode)) if v]
    base = config.scenario_file or DEFAULT_SCENARIO_FILE
    trials: list[PointTrial] = []
    for point in _points(axes):
        name = point_name(point)
        pdir = out / "points" / name
        over = point_trial_overrides(config, point, pdir, fixed)
        for k in range(config.seeds):
            seed = trial_seed(config.seed, "sweep", "", "", k)
            sc = load_scenario(base, [
                *fixed, *over,
                f"duration={float(config.duration)!r}", f"seed={seed}"])
            d = pdir / f"seed{k}"
            t = PointTrial(name, {f: _value(v) for f, v in point}, k, sc,
                           str(d))
            trials.append(_resume_state(t, scenario_to_yaml(sc), overwrite))
    return trials


def point_trial_overrides(config: SweepConfig, point, pdir: Path,
                          fixed: Sequence[str]) -> list[str]:
    """The ``--set``-style overrides a point adds to ``fixed`` for its
    trials: its scenario fields, checked (``SweepError`` naming the point),
    and, when the point or ``--set`` has ``params.`` fields,
    ``params_file=`` of the parameter file written for it to
    ``pdir/params.yaml`` (the scenario's own parameter file with those
    fields)."""
    name = point_name(point)
    over = point_overrides(point)
    scen = [o for o in over if not o.startswith(PARAMS_PREFIX)]
    par = [o for o in (*config.overrides, *over) if o.startswith(PARAMS_PREFIX)]
    try:
        sc0 = load_scenario(config.scenario_file or
                                    DEFAULT_SCENARIO_FILE, [*fixed, *scen])
    except ScenarioError as e:
        raise SweepError(f"{name}: {str(e).splitlines()[0]}") from e
    if not par:
        return scen
    return [*scen, "params_file=" + _params_file(sc0.params_file, par,
                                                 pdir / "params.yaml")]


def _check_definition(out: Path, config: SweepConfig, overwrite: bool) -> None:
    f = out / DEFINITION
    if f.is_file() and not overwrite:
        try:
            old = json.loads(f.read_text())
        except ValueError:
            old = None
        if old != json.loads(json.dumps(config.definition())):
            raise SweepError(f"--out {out}: holds another sweep ({DEFINITION} "
                             "differs); same flags to resume it, --overwrite "
                             "to replace it, or another --out")


def _resume_state(t: PointTrial, planned_yaml: str, overwrite: bool) -> PointTrial:
    state = resume_state(t.out_dir, planned_yaml)
    if state == "empty":
        return t
    if overwrite:
        return dc.replace(t, overwrite=True)
    if state == "other":
        raise SweepError(f"--out: {t.out_dir} holds a run of another "
                         "scenario; --overwrite replaces it, or choose "
                         "another --out")
    done = state == "complete"   # every file on disk (run_folder.py)
    return dc.replace(t, finished=done, overwrite=not done)


def run_point(t: PointTrial) -> dict:
    """One trial (worker): simulate into its run folder; the metrics."""
    r = run_simulation(t.scenario, out_dir=t.out_dir, overwrite=t.overwrite)
    return {"status": "interrupted" if r.interrupted else "ok",
            "wall_time_s": r.wall_time}


@dc.dataclass
class SweepResult:
    out_dir: Path
    trials: list[PointTrial]
    status: dict[str, dict]      # key -> {"status", "error", ...}
    interrupted: bool
    n_run: int
    wall_time_s: float

    @property
    def failed(self) -> list[str]:
        return [k for k, s in self.status.items() if s["status"] == "error"]


def run_sweep(config: SweepConfig, trials: Sequence[PointTrial],
              out_dir: str | Path) -> SweepResult:
    """Run the unfinished trials, then write the table, figures and report
    (:func:`~exo_drake.experiments.batch.sweep_report.write_sweep_report`)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_text(out / DEFINITION, json.dumps(config.definition(), indent=1))
    todo = [t for t in trials if not t.finished]
    status = {t.key: {"status": "ok", "error": None, "resumed": True}
              for t in trials if t.finished}
    t0 = time.perf_counter()
    interrupted = False
    if todo:
        jobs = cap_jobs(config.jobs)[0]
        with dask_client(jobs=max(1, min(jobs, len(todo))),
                         scheduler=config.scheduler, log_dir=out) as client:
            res, interrupted = run_tasks(
                client, todo, run_point, key=lambda t: t.key,
                progress=config.progress, desc="sweep",
                status_of=lambda r: (r.value or {}).get("status", r.status))
        for k, r in res.items():
            st = (r.value or {}).get("status", r.status)
            status[k] = {"status": st, "error": r.error if st != "ok" else None,
                         "traceback": r.traceback, "resumed": False}
    wall = time.perf_counter() - t0
    result = SweepResult(out, list(trials), status, interrupted, len(todo), wall)
    write_sweep_report(config, result, axes_of(config))
    return result
