"""The options of the paper's experiments (:class:`ExperimentConfig`, the
``exo-drake experiment`` flags): the protocol's conditions (Section IV),
its subjects, trial length and discard, the friction chirps, the
statistics' unit; checked once by the one checker (:data:`EXPERIMENT_TABLE`)
where they are made. Planning and running them:
:mod:`exo_drake.experiments.protocol.experiment`."""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np

from exo_drake.config import checker
from exo_drake.config.checker import Table, number, one_of, rule
from exo_drake.config.scenario import fields_clash
from exo_drake.experiments.friction.chirp import AMPLITUDES, CHIRP_T
from exo_drake.logs.paper_values import CLOSED_CHAIN
from exo_drake.runs.workers import cap_jobs

EXPERIMENTS = ("transparency", "haptic", "friction")
# the scenario fields every trial gets from the experiment, never by --set
# (a --set that refines a condition, controller.form=diagram, is applied
# after it in every condition)
SET_BY_EXPERIMENT = {
    "controller.kind": "the experiment's conditions",
    "controller.observer": "the experiment's conditions",
    "mode": "the experiment's conditions",
    "drive": "the experiment's conditions",
    "subject": "--subjects",
    "duration": "--duration",
    "seed": "--seed (each trial's own, derived from it)",
}
# The fourth condition (c4, not in the paper): WECC with its double stance
# on the closed chain, the load cells and β M q̈ -- exactly
# models/scenarios/wecc_closed_chain.yaml over the defaults (tested).
CLOSED_CHAIN_OVERRIDES = (
    "controller.double_stance=closed_chain",
    "controller.estimator.foot_forces=load_cells",
    "controller.estimator.inertia=measured",
    "controller.estimator.inertia_gain=0.8",
    "sensors.load_cells.enabled=true",
)
# Condition -> scenario overrides, as Section IV (and c4).
PROTOCOLS: dict[str, dict[str, tuple[str, ...]]] = {
    "transparency": {
        "no-drive": ("controller=none", "drive=no-drive", "mode=transparent"),
        "simplified": ("controller=simplified", "drive=on", "mode=transparent"),
        "wecc": ("controller=wecc", "drive=on", "mode=transparent"),
        CLOSED_CHAIN: ("controller=wecc", "drive=on", "mode=transparent",
                       *CLOSED_CHAIN_OVERRIDES),
    },
    "haptic": {
        "simplified": ("controller=simplified", "drive=on", "mode=haptic"),
        "wecc": ("controller=wecc", "drive=on", "mode=haptic"),
        CLOSED_CHAIN: ("controller=wecc", "drive=on", "mode=haptic",
                       *CLOSED_CHAIN_OVERRIDES),
    },
}
# --conditions: every condition of PROTOCOLS (default), in their order;
# Section IV's own are c1-c3 (the closed chain, c4, is the project's).
PROTOCOL_CONDITIONS = tuple(dict.fromkeys(c for p in PROTOCOLS.values() for c in p))
PAPER_CONDITIONS = ("no-drive", "simplified", "wecc")
# --subjects N takes the first N (the cohort mean first, then mean -/+ 1 SD).
SUBJECT_ORDER = ("mean", "light", "heavy")
DEFAULT_DURATION_S = 65.0   # Section IV-A: "three trials of around 65 s"
DEFAULT_TRIALS = 3
DISCARD_S = 5.0             # Section IV-A
SHORT_DISCARD_S = 1.0       # trials < 2 * DISCARD_S (see module doc)
MAX_DURATION_S = 3600.0
LEGS = ("left", "right")
DEFAULT_NOISE_NM = 0.1      # strain-gauge noise of every trial (module doc)



class ExperimentError(ValueError):
    """A bad experiment option; the message names the flag and its range."""


@dc.dataclass
class ExperimentConfig:
    """Options of :func:`run_experiment`; field = ``exo-drake experiment``
    flag (``--subjects``, ``--trials``, ...)."""

    experiments: tuple[str, ...] = ("transparency",)
    # the walking conditions to run (--conditions), of PROTOCOL_CONDITIONS
    conditions: tuple[str, ...] = PROTOCOL_CONDITIONS
    subjects: int = 3
    trials: int = DEFAULT_TRIALS
    duration: float = DEFAULT_DURATION_S
    jobs: int | None = None           # None -> os.cpu_count()
    seed: int = 0
    overrides: tuple[str, ...] = ()   # extra "key=value" for every trial
    scenario_file: str | None = None  # None -> models/scenarios/default.yaml
    discard_s: float | None = None    # None -> 5 s (>= 10 s trials) else 1 s
    friction_amplitudes: tuple[float, ...] = AMPLITUDES
    friction_period: float = CHIRP_T
    friction_legs: tuple[str, ...] = LEGS
    progress: bool = True
    command: str = ""                 # recorded in the report
    noise: float = DEFAULT_NOISE_NM   # strain-gauge noise std [Nm] of trials
    statistics: str = "trial"         # test unit: "trial" means or "cycle"
    record: bool = False              # one trial's Meshcat replay (replay.html)
    scheduler: str | None = None      # Dask scheduler address; None: local

    def validate(self) -> "ExperimentConfig":
        """``self`` (its experiments and amplitudes normalised), or
        :class:`ExperimentError` naming the flag of the first bad option
        (:data:`EXPERIMENT_TABLE`); checked once, where the options are
        made (the command line, :func:`run_experiment`)."""
        checker.check(self, EXPERIMENT_TABLE, ExperimentError)
        self.experiments = tuple(dict.fromkeys(self.experiments))
        self.conditions = tuple(c for c in PROTOCOL_CONDITIONS
                                if c in self.conditions)
        self.friction_amplitudes = tuple(float(a) for a in
                                         self.friction_amplitudes)
        return self

    @property
    def n_jobs(self) -> int:
        """Workers to start: ``--jobs`` (default: the cores), capped by
        :func:`cap_jobs`."""
        return cap_jobs(self.jobs)[0]

    def discard_for(self, duration: float) -> float:
        if self.discard_s is not None:
            return float(self.discard_s)
        return DISCARD_S if duration >= 2 * DISCARD_S else SHORT_DISCARD_S

    def notes(self) -> list[str]:
        """Warnings worth printing before a run (e.g. short trials)."""
        out = []
        walking = any(e in PROTOCOLS for e in self.experiments)
        if walking and self.discard_s is None and self.duration < 2 * DISCARD_S:
            out.append(
                f"--duration {self.duration:g} s is shorter than "
                f"{2 * DISCARD_S:g} s: only the first {SHORT_DISCARD_S:g} s are "
                f"discarded instead of the paper's {DISCARD_S:g} s, so the "
                "cycles include the start-up transient (fine for a smoke test, "
                "not for numbers to compare with the paper)")
        if walking and self.duration < 4.0:
            out.append(f"--duration {self.duration:g} s: a gait cycle is two "
                       "1.5 s steps; trials this short will likely have no "
                       "complete cycle and add no data to the tables")
        n, why = cap_jobs(self.jobs)
        if why:
            out.append(why)
        if walking and self.noise == 0 and not any(
                o.startswith("sensors.") for o in self.overrides):
            out.append("--noise 0: noiseless sensors make the trials of a "
                       "condition and subject identical; the report will "
                       "show no test")
        return out


def _flag(flag: str, spec):
    return dc.replace(spec, names=(flag,))


def _set_by_experiment(overrides, config=None) -> str:
    """The one-line error of the first --set item of a field the
    experiment sets itself, or ''."""
    for o in overrides:
        key = o.partition("=")[0].strip()
        for field, by in SET_BY_EXPERIMENT.items():
            if fields_clash(key, field):
                return f"--set {o}: {field} is set by {by}"
    return ""


def _conditions_problem(conditions, config) -> str:
    """Why ``--conditions`` is bad (one line, without the flag), or '':
    a name not in :data:`PROTOCOL_CONDITIONS`, or one that none of the walking
    experiments asked for has (it would run nothing)."""
    names = list(conditions) if isinstance(conditions, (list, tuple)) else []
    if not names or not all(isinstance(x, str) and x in PROTOCOL_CONDITIONS
                            for x in names):
        got = ((",".join(map(str, names)) or "nothing")
               if isinstance(conditions, (list, tuple)) else repr(conditions))
        return (f"each one of {','.join(PROTOCOL_CONDITIONS)} (the paper's "
                f"protocol alone: {','.join(PAPER_CONDITIONS)}), got {got}")
    walking = [e for e in config.experiments if e in PROTOCOLS]
    for x in names:
        if walking and not any(x in PROTOCOLS[e] for e in walking):
            theirs = dict.fromkeys(k for e in walking for k in PROTOCOLS[e])
            return (f"{x} is not a condition of {' or '.join(walking)} "
                    f"(theirs: {','.join(theirs)})")
    return ""


EXPERIMENT_TABLE: Table = (
    ("experiments", _flag("experiment", rule(
        lambda e, c: bool(e) and all(x in EXPERIMENTS for x in e),
        lambda e, c: f"each one of {list(EXPERIMENTS)} (or 'all'), got "
                     f"{list(e)}"))),
    ("conditions", _flag("--conditions", rule(
        lambda x, c: not _conditions_problem(x, c), _conditions_problem))),
    ("subjects", _flag("--subjects", rule(
        lambda n, c: _is_int(n) and 1 <= n <= len(SUBJECT_ORDER),
        lambda n, c: f"must be an integer in 1..{len(SUBJECT_ORDER)} "
                     f"(subjects {', '.join(SUBJECT_ORDER)} in that order), "
                     f"got {n!r}"))),
    ("trials", _flag("--trials", number(1, integer=True))),
    ("duration", _flag("--duration", rule(
        lambda d, c: _is_num(d) and 0 < d <= MAX_DURATION_S,
        lambda d, c: f"must be in (0, {MAX_DURATION_S:g}] s (> "
                     f"{2 * DISCARD_S:g} s recommended: the first "
                     f"{DISCARD_S:g} s are discarded), got {d!r}"))),
    ("jobs", _flag("--jobs", rule(
        lambda j, c: j is None or (_is_int(j) and j >= 1),
        lambda j, c: f"must be an integer >= 1, got {j!r}"))),
    ("noise", _flag("--noise", number(0, 10, unit=" Nm"))),
    ("statistics", _flag("--statistics", one_of("trial", "cycle"))),
    ("seed", _flag("--seed", number(0, (2 ** 32, "2^32"), hi_open=True,
                                    integer=True))),
    ("discard_s", _flag("--discard", rule(
        lambda x, c: x is None or (_is_num(x) and 0 <= x < c.duration),
        lambda x, c: f"must be in [0, duration={c.duration:g}) s, got "
                     f"{x!r}"))),
    ("friction_amplitudes", _flag("--friction-amplitudes", rule(
        lambda a, c: bool(a) and all(_is_num(x) and 0 < x <= 80 for x in a),
        lambda a, c: f"each in (0, 80] Nm (the torque limit), got "
                     f"{list(a)}"))),
    ("friction_period", _flag("--friction-period", rule(
        lambda t, c: _is_num(t) and 1.0 <= t <= MAX_DURATION_S,
        lambda t, c: f"must be in [1, {MAX_DURATION_S:g}] s (T of eq. 12, "
                     f"paper 60 s), got {t!r}"))),
    ("overrides", rule(lambda o, c: not _set_by_experiment(o),
                       _set_by_experiment, whole=True)),
    ("friction_legs", rule(
        lambda legs, c: bool(legs) and all(x in LEGS for x in legs),
        lambda legs, c: f"each one of {list(LEGS)}, got {list(legs)}")),
)


def _is_int(x) -> bool:
    return isinstance(x, (int, np.integer)) and not isinstance(x, bool)


def _is_num(x) -> bool:
    return isinstance(x, (int, float, np.integer, np.floating)) \
        and not isinstance(x, bool) and math.isfinite(float(x))
