"""``exo-drake tune``: the paper's virtual-mass rule (Section III-B), automated.

Each of the six masses of Table IV is lowered, the others held, by
bisection in log scale until the walk of any subject is unstable
(:func:`exo_drake.logs.stability.verdict`); the tuned set is every mass at
its lowest stable value x ``margin``, and if that set is unstable together
a common factor moves it back towards Table IV. Each evaluation is one
simulated walk under ``points/`` on Dask; a rerun reuses finished walks.
Algorithm and outputs: docs/tuning.md.
"""

from __future__ import annotations

import dataclasses as dc
import json
import math
import time
from pathlib import Path
from typing import Sequence

from exo_drake.runs.cluster import dask_client, run_tasks
from exo_drake.experiments.protocol.options import DEFAULT_NOISE_NM
from exo_drake.experiments.protocol.experiment import trial_seed
from exo_drake.experiments.batch.sweep import (PARAMS_PREFIX, PointTrial,
                                               SweepError, _params_file,
                                               _resume_state, run_point)
from exo_drake.experiments.batch.tune_report import (JOINT, TABLE_IV, TUNED,
                                                     write_tune_report)
from exo_drake.runs.workers import cap_jobs
from exo_drake.runs.run_folder import write_text
from exo_drake.config.params import load_params
from exo_drake.config import checker
from exo_drake.config.checker import Table, number, rule
from exo_drake.config.scenario import (DEFAULT_SCENARIO_FILE, ScenarioError,
                                       load_scenario, load_subjects,
                                       scenario_to_yaml)

MASSES = tuple(f"{g}.{link}" for g in ("single", "double")
               for link in ("backpack", "thigh", "shank"))
DEFINITION = "tune.json"


class TuneError(ValueError):
    """A bad tune option: one line naming the flag and the allowed range."""


def mass_field(mass: str) -> str:
    """``single.thigh`` -> ``virtual_mass_single.thigh`` (ExoParams)."""
    g, link = mass.split(".")
    return f"virtual_mass_{g}.{link}"


def table_iv(params_file: str = "") -> dict[str, float]:
    """Every mass's value [kg] in the parameter file (Table IV by default),
    read once."""
    p = load_params(params_file or None)
    out = {}
    for m in MASSES:
        g, link = mass_field(m).split(".")
        out[m] = float(getattr(getattr(p, g), link))
    return out


@dc.dataclass
class TuneConfig:
    """Options of ``exo-drake tune`` (module docstring)."""

    masses: tuple[str, ...] = MASSES
    subjects: tuple[str, ...] = ("light", "mean", "heavy")
    lowest: float = 0.1
    steps: int = 4
    margin: float = 1.25
    duration: float = 10.0
    noise: float = DEFAULT_NOISE_NM
    overrides: tuple[str, ...] = ()
    scenario_file: str | None = None
    seed: int = 0
    jobs: int | None = None
    scheduler: str | None = None
    progress: bool = True
    command: str = ""

    def definition(self) -> dict:
        """What makes two tunings the same (``tune.json``)."""
        d = dc.asdict(self)
        for k in ("jobs", "scheduler", "progress", "command"):
            d.pop(k)
        return d

    def validate(self) -> "TuneConfig":
        """``self``, or :class:`TuneError` naming the flag of the first bad
        option (:func:`tune_table`); checked once, where it is made (the
        command line, or :func:`run_tune` for one built in code)."""
        return checker.check(self, tune_table(), TuneError)


def _flag(flag: str, spec):
    return dc.replace(spec, names=(flag,))


def _bad_override(overrides) -> str:
    """The one-line error of the first --set item tune cannot take, or ''."""
    masses = [PARAMS_PREFIX + mass_field(m) for m in MASSES]
    for o in overrides:
        key = o.split("=", 1)[0].strip()
        if key in masses:
            return f"--set {o}: the virtual masses are what tune varies"
        if key in ("subject", "duration", "seed"):
            return f"--set {o}: use --subjects / --duration"
    return ""


def tune_table() -> Table:
    """The rows :meth:`TuneConfig.validate` checks."""
    known = load_subjects()
    return (
        ("masses", _flag("--mass", rule(
            lambda ms, c: bool(ms) and all(m in MASSES for m in ms)
            and len(set(ms)) == len(ms),
            lambda ms, c: f"each one of {', '.join(MASSES)} at most once, "
                          f"got {', '.join(ms) or 'none'}"))),
        ("subjects", _flag("--subjects", rule(
            lambda ss, c: bool(ss) and all(x in known for x in ss),
            lambda ss, c: f"names from models/subjects.yaml "
                          f"({', '.join(known)}), got {', '.join(ss) or 'none'}"))),
        ("lowest", _flag("--lowest", number(0.01, 0.9))),
        ("margin", _flag("--margin", number(1.0, 3.0))),
        ("duration", _flag("--duration", number(3.0, 600.0))),
        ("noise", _flag("--noise", number(0.0, 10.0))),
        ("steps", _flag("--steps", rule(
            lambda n, c: isinstance(n, int) and not isinstance(n, bool)
            and 1 <= n <= 12, lambda n, c: f"an integer in 1..12, got {n!r}"))),
        ("overrides", rule(lambda o, c: not _bad_override(o),
                           lambda o, c: _bad_override(o), whole=True)),
    )


@dc.dataclass
class Evaluation:
    """One walk: a point (``mass`` at ``scale`` x Table IV, or the whole
    set ``TABLE_IV`` / ``TUNED``) on one subject, and its verdict."""

    point: str
    subject: str
    scales: dict                 # mass -> scale of its Table IV value
    trial: PointTrial
    stability: dict | None = None
    metrics: dict | None = None
    status: str = "planned"
    error: str | None = None

    @property
    def stable(self) -> bool | None:
        return None if self.stability is None else bool(
            self.stability["stable"])


def _point_name(scales: dict) -> str:
    if not scales:
        return TABLE_IV
    return ",".join(f"{m}={s:.4g}" for m, s in sorted(scales.items()))


class Tuner:
    """Plans, runs (on one Dask client) and records the evaluations."""

    def __init__(self, config: TuneConfig, out_dir: str | Path, *,
                 overwrite: bool = False) -> None:
        self.config = config      # checked (TuneConfig.validate)
        self.out = Path(out_dir)
        self.overwrite = overwrite
        self.base = config.scenario_file or str(DEFAULT_SCENARIO_FILE)
        self._check_definition()
        fixed = [f"sensors.torque_noise_std={float(config.noise)!r}",
                 f"duration={float(config.duration)!r}"]
        self.fixed = fixed + [o for o in config.overrides
                              if not o.startswith(PARAMS_PREFIX)]
        self.fixed_params = [o for o in config.overrides
                             if o.startswith(PARAMS_PREFIX)]
        try:
            sc = load_scenario(self.base, self.fixed)
        except ScenarioError as e:
            raise TuneError(f"--set: {str(e).splitlines()[0]}") from e
        self.params_file = sc.params_file
        if self.fixed_params:   # the fixed parameter overrides' file
            self.params_file = self._params(sc.params_file, self.fixed_params,
                                            self.out / "params.yaml")
        self.table_iv = table_iv(self.params_file)
        self.evaluations: dict[str, Evaluation] = {}
        self.wall_time_s = 0.0
        self.n_run = 0

    def _check_definition(self) -> None:
        f = self.out / DEFINITION
        if f.is_file() and not self.overwrite:
            try:
                old = json.loads(f.read_text())
            except ValueError:
                old = None
            if old != json.loads(json.dumps(self.config.definition())):
                raise TuneError(f"--out {self.out}: holds another tuning "
                                f"({DEFINITION} differs); the same flags "
                                "resume it, --overwrite replaces it")

    @staticmethod
    def _params(base: str, overrides: Sequence[str], path: Path) -> str:
        """``base`` with the ``params.`` overrides, written to ``path``."""
        try:
            return _params_file(base, overrides, path)
        except SweepError as e:
            raise TuneError(str(e)) from e

    def evaluation(self, scales: dict, subject: str,
                   point: str | None = None) -> Evaluation:
        """The walk of ``subject`` with the masses at ``scales`` (others
        at Table IV), planned once."""
        name = point or _point_name(scales)
        key = f"{name}/{subject}"
        if key in self.evaluations:
            return self.evaluations[key]
        pdir = self.out / "points" / name
        over = [f"{PARAMS_PREFIX}{mass_field(m)}="
                f"{self.table_iv[m] * s!r}" for m, s in sorted(scales.items())]
        extra = []
        if over:
            path = pdir / "params.yaml"
            if not path.is_file() or self.overwrite:
                self._params(self.params_file, over, path)
            extra = [f"params_file={path}"]
        elif self.params_file:
            extra = [f"params_file={self.params_file}"]
        seed = trial_seed(self.config.seed, "tune", "", subject, 0)
        sc = load_scenario(self.base, [
            *self.fixed, *extra, f"subject={subject}", f"seed={seed}"])
        t = PointTrial(name, dict(scales), 0, sc, str(pdir / subject))
        t = _resume_state(t, scenario_to_yaml(sc), self.overwrite)
        ev = Evaluation(name, subject, dict(scales), t)
        if t.finished:
            self._read(ev, "ok")
        self.evaluations[key] = ev
        return ev

    def _read(self, ev: Evaluation, status: str) -> None:
        ev.status = status
        m = Path(ev.trial.out_dir) / "metrics.json"
        if status == "ok" and m.is_file():
            ev.metrics = json.loads(m.read_text())
            ev.stability = ev.metrics.get("stability")

    def run(self, evaluations: Sequence[Evaluation], client,
            desc: str) -> bool:
        """Run the unfinished ones; True if interrupted."""
        todo = [e for e in evaluations if e.stability is None
                and e.status == "planned"]
        if not todo:
            return False
        t0 = time.perf_counter()
        res, interrupted = run_tasks(
            client, [e.trial for e in todo], run_point,
            key=lambda t: f"{t.point}/{Path(t.out_dir).name}",
            progress=self.config.progress, desc=desc,
            status_of=lambda r: (r.value or {}).get("status", r.status))
        self.wall_time_s += time.perf_counter() - t0
        self.n_run += len(todo)
        for e in todo:
            r = res[f"{e.trial.point}/{e.subject}"]
            st = (r.value or {}).get("status", r.status)
            self._read(e, st)
            if st != "ok":
                e.error = r.error
        return interrupted

    def stable(self, scales: dict, point: str | None = None) -> bool | None:
        """Stable on every subject (None: a walk did not finish)."""
        evs = [self.evaluation(scales, s, point) for s in self.config.subjects]
        if any(e.stable is None for e in evs):
            return None
        return all(e.stable for e in evs)


@dc.dataclass
class Bracket:
    """Bisection state of one mass, in scales of its Table IV value."""

    mass: str
    unstable: float | None   # the highest scale found unstable
    stable: float | None     # the lowest scale found stable
    history: list = dc.field(default_factory=list)   # (scale, stable)

    @property
    def open(self) -> bool:
        return self.unstable is not None and self.stable is not None


@dc.dataclass
class TuneResult:
    config: TuneConfig
    out_dir: Path
    table_iv: dict            # mass -> kg
    brackets: dict            # mass -> Bracket
    baseline_stable: bool | None
    tuned_scales: dict        # mass -> scale (x margin, <= 1)
    tuned_stable: bool | None
    joint_history: list       # (t, stable) of step 4
    final_scales: dict        # mass -> scale of the final set
    final_stable: bool | None
    evaluations: list
    interrupted: bool
    n_run: int
    wall_time_s: float

    def minimum(self, mass: str) -> float | None:
        """The lowest stable value found [kg] (None: none stable)."""
        b = self.brackets[mass]
        return None if b.stable is None else b.stable * self.table_iv[mass]


def run_tune(config: TuneConfig, out_dir: str | Path, *,
             overwrite: bool = False, checked: bool = False) -> TuneResult:
    """The whole tuning (module docstring); writes ``tune.json`` first and
    the report (:func:`~exo_drake.experiments.batch.tune_report.
    write_tune_report`) last. ``checked``: ``config`` was checked where it
    was made (the command line); else it is checked here."""
    if not checked:
        config.validate()
    tuner = Tuner(config, out_dir, overwrite=overwrite)
    out = tuner.out
    out.mkdir(parents=True, exist_ok=True)
    write_text(out / DEFINITION, json.dumps(config.definition(), indent=1))
    cfg = tuner.config
    brackets = {m: Bracket(m, None, None) for m in cfg.masses}
    baseline: bool | None = None
    tuned_stable: bool | None = None
    tuned: dict = {}
    joint: list = []
    final: dict = {}
    final_stable: bool | None = None
    interrupted = False
    jobs = max(1, min(cap_jobs(cfg.jobs)[0],
                      len(cfg.masses) * len(cfg.subjects)))

    def do_round(points: list[dict], desc: str, named=None) -> bool:
        evs = [tuner.evaluation(p, s, named) for p in points
               for s in cfg.subjects]
        return tuner.run(evs, client, desc)

    with dask_client(jobs=jobs, scheduler=cfg.scheduler, log_dir=out) as client:
        # Round 0: Table IV and every mass at the lowest scale.
        interrupted = do_round([{}] + [{m: cfg.lowest} for m in cfg.masses],
                               "tune round 0")
        baseline = tuner.stable({})
        for m, b in brackets.items():
            if baseline:
                b.stable = 1.0
                b.history.append((1.0, True))
            low_ok = tuner.stable({m: cfg.lowest})
            if low_ok is not None:
                b.history.append((cfg.lowest, low_ok))
                if low_ok:
                    b.stable, b.unstable = cfg.lowest, None
                else:
                    b.unstable = cfg.lowest
        # Rounds 1..steps: bisection in log scale.
        for k in range(1, cfg.steps + 1):
            if interrupted or not baseline:
                break
            open_ = [b for b in brackets.values() if b.open]
            if not open_:
                break
            mids = {}
            for b in open_:
                assert b.unstable is not None and b.stable is not None
                mids[b.mass] = math.sqrt(b.unstable * b.stable)
            interrupted = do_round([{m: s} for m, s in mids.items()],
                                   f"tune round {k}")
            for m, s in mids.items():
                ok = tuner.stable({m: s})
                if ok is None:
                    continue
                brackets[m].history.append((s, ok))
                if ok:
                    brackets[m].stable = s
                else:
                    brackets[m].unstable = s
        # The tuned set, every mass at its minimum x margin.
        if baseline and not interrupted:
            tuned = {m: min(1.0, b.stable * cfg.margin)
                     for m, b in brackets.items() if b.stable is not None}
            if all(s == 1.0 for s in tuned.values()):   # Table IV itself
                tuned_stable = baseline
            else:
                interrupted = do_round([tuned], "tune: tuned set", TUNED)
                tuned_stable = tuner.stable(tuned, TUNED)
            final = dict(tuned) if tuned_stable else {}
        # Step 4: the whole set back towards Table IV until stable.
        if tuned_stable is False and not interrupted:
            lo, hi = 0.0, 1.0
            for k in range(1, cfg.steps + 1):
                t = 0.5 * (lo + hi)
                scales = {m: s ** (1.0 - t) for m, s in tuned.items()}
                name = f"{JOINT}={t:.4g}"
                interrupted = do_round([scales], f"tune: joint step {k}", name)
                ok = tuner.stable(scales, name)
                if ok is None:
                    break
                joint.append((t, ok))
                hi, lo = (t, lo) if ok else (hi, t)
            final = {m: s ** (1.0 - hi) for m, s in tuned.items()}
            final_stable = True if hi < 1.0 else baseline   # 1: Table IV
        else:
            final_stable = tuned_stable
    result = TuneResult(cfg, out, dict(tuner.table_iv), brackets, baseline,
                        tuned, tuned_stable, joint, final, final_stable,
                        list(tuner.evaluations.values()),
                        interrupted, tuner.n_run, tuner.wall_time_s)
    write_tune_report(result)
    return result
