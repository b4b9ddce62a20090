"""Gait segmentation from the vertical ground reaction force (Section IV-C).

Per leg, ``Fz`` -> contact by a threshold with hysteresis (ON above
``on_threshold``, OFF below ``off_threshold``), short contacts and gaps
merged away; events refined to where the force leaves / returns to
``onset_level``. A cycle runs heel strike -> next heel strike of the same leg
with exactly one toe-off (stance [HS, TO), swing [TO, HS')); its stance
splits by the other leg's contact into windows (:meth:`Segmentation.windows`:
initial double stance, single stance, terminal double stance); cycles
starting before ``t[0] + discard_s`` (5 s) are dropped. Thresholds are
fractions of the 95th percentile of ``Fz_left + Fz_right`` with absolute
floors.
"""

from __future__ import annotations

import dataclasses as dc
from typing import Mapping

import numpy as np

from exo_drake.config import checker
from exo_drake.config.checker import Table, number, rule
from exo_drake.logs.log_schema import LEGS

# The windows of a gait cycle (Segmentation.windows), in the order they come.
WINDOWS = ("initial_double_stance", "single_stance", "terminal_double_stance",
           "swing")


@dc.dataclass
class SegmentationConfig:
    """Thresholds and windows of :func:`segment`.

    ``on_threshold`` / ``off_threshold`` [N]: explicit hysteresis levels;
    ``None`` -> ``on_fraction`` / ``off_fraction`` of the weight level,
    at least ``min_on_n`` / ``min_off_n``. ``onset_level`` [N] (``None`` ->
    half of the off threshold) is where events are placed.
    """

    on_threshold: float | None = None
    off_threshold: float | None = None
    on_fraction: float = 0.05
    off_fraction: float = 0.03
    min_on_n: float = 20.0
    min_off_n: float = 10.0
    onset_level: float | None = None
    min_stance_s: float = 0.10
    min_swing_s: float = 0.10
    min_cycle_s: float = 0.4
    max_cycle_s: float = 6.0
    discard_s: float = 5.0

    def validate(self) -> "SegmentationConfig":
        """``self``, or ValueError naming the first field out of range."""
        return checker.check(self, SEGMENTATION_TABLE, ValueError,
                             prefix="SegmentationConfig.")


SEGMENTATION_TABLE: Table = (
    ("on_fraction", number(0, 1, lo_open=True, hi_open=True)),
    ("off_fraction", number(0, 1, lo_open=True, hi_open=True)),
    ("off_fraction", rule(lambda x, c: x < c.on_fraction,
                          "must be below on_fraction (hysteresis)")),
    *((f, number(0)) for f in ("min_on_n", "min_off_n", "min_stance_s",
                               "min_swing_s", "min_cycle_s", "max_cycle_s",
                               "discard_s")),
    ("min_cycle_s", rule(lambda x, c: x < c.max_cycle_s,
                         "must be below max_cycle_s")),
    ("off_threshold", rule(
        lambda x, c: x is None or c.on_threshold is None or x < c.on_threshold,
        "must be below on_threshold (hysteresis)")),
)


@dc.dataclass(frozen=True)
class Cycle:
    """One gait cycle of one leg, as sample indices into the log:
    stance = [start, toe_off), swing = [toe_off, end), whole = [start, end)."""

    leg: str
    start: int
    toe_off: int
    end: int

    @property
    def stance(self) -> slice:
        return slice(self.start, self.toe_off)

    @property
    def swing(self) -> slice:
        return slice(self.toe_off, self.end)

    @property
    def whole(self) -> slice:
        return slice(self.start, self.end)

    def phase(self, name: str) -> slice:
        if name not in ("stance", "swing", "whole"):
            raise ValueError(f"phase: must be stance|swing|whole, got {name!r}")
        return getattr(self, name)

    def stance_fraction(self) -> float:
        return (self.toe_off - self.start) / (self.end - self.start)


@dc.dataclass
class LegEvents:
    """Events of one leg: sample indices and the boolean contact signal."""

    heel_strikes: np.ndarray
    toe_offs: np.ndarray
    contact: np.ndarray


@dc.dataclass
class Segmentation:
    """Result of :func:`segment`: events per leg and the valid cycles."""

    t: np.ndarray
    events: dict[str, LegEvents]
    cycles: list[Cycle]
    on_threshold: float
    off_threshold: float
    onset_level: float

    def windows(self, c: Cycle) -> dict[str, slice]:
        """The stance windows of cycle ``c`` by the other leg's contact
        signal, and its swing: ``WINDOWS`` name -> slice. Initial double
        stance = [heel strike, first sample the other foot is off), single
        stance = up to the last such sample, terminal double stance = the
        rest of the stance; a stance whose other foot never leaves the
        ground is all initial double stance."""
        other = "right" if c.leg == "left" else "left"
        off = ~self.events[other].contact[c.start:c.toe_off]
        idx = np.flatnonzero(off)
        if idx.size:
            a, b = c.start + int(idx[0]), c.start + int(idx[-1]) + 1
        else:
            a = b = c.toe_off
        return {"initial_double_stance": slice(c.start, a),
                "single_stance": slice(a, b),
                "terminal_double_stance": slice(b, c.toe_off),
                "swing": c.swing}

    def cycles_of(self, leg: str) -> list[Cycle]:
        return [c for c in self.cycles if c.leg == leg]

    def stance_mask(self, leg: str) -> np.ndarray:
        """True on samples inside a stance phase of a valid cycle of ``leg``."""
        m = np.zeros(self.t.shape[0], dtype=bool)
        for c in self.cycles_of(leg):
            m[c.stance] = True
        return m

    def swing_mask(self, leg: str) -> np.ndarray:
        """True on samples inside a swing phase of a valid cycle of ``leg``."""
        m = np.zeros(self.t.shape[0], dtype=bool)
        for c in self.cycles_of(leg):
            m[c.swing] = True
        return m

    def step_times(self) -> np.ndarray:
        """Time between consecutive heel strikes of opposite legs [s]
        (the metronome step, 1.5 s at 40 bpm), over valid cycles."""
        hs = sorted((c.start, c.leg) for c in self.cycles)
        dt = [self.t[b] - self.t[a] for (a, la), (b, lb) in zip(hs, hs[1:])
              if la != lb]
        return np.asarray(dt, dtype=float)


def hysteresis_contact(fz: np.ndarray, on: float, off: float) -> np.ndarray:
    """Contact signal: switches on above ``on``, off below ``off``."""
    fz = np.asarray(fz, dtype=float)
    out = np.zeros(fz.shape[0], dtype=bool)
    state = bool(fz[0] > on) if fz.size else False
    for i, f in enumerate(fz):
        if state and f < off:
            state = False
        elif not state and f > on:
            state = True
        out[i] = state
    return out


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) index pairs of the True runs of ``mask``."""
    d = np.diff(np.r_[0, mask.astype(np.int8), 0])
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1)
    return list(zip(starts.tolist(), ends.tolist()))


def _clean(mask: np.ndarray, min_on: int, min_off: int) -> np.ndarray:
    """Fill off-gaps shorter than ``min_off`` samples (between two contacts),
    then drop contacts shorter than ``min_on`` samples."""
    m = mask.copy()
    runs = _runs(m)
    for (s0, e0), (s1, _e1) in zip(runs, runs[1:]):
        if s1 - e0 < min_off:
            m[e0:s1] = True
    for s, e in _runs(m):
        if e - s < min_on:
            m[s:e] = False
    return m


def detect_events(t: np.ndarray, fz: np.ndarray, *, on: float, off: float,
                  onset_level: float, min_stance_s: float = 0.1,
                  min_swing_s: float = 0.1) -> LegEvents:
    """Heel strikes and toe-offs of one leg from its vertical GRF.

    Returns sample indices: a heel strike is the first sample of a contact
    (refined to ``onset_level``), a toe-off the first sample after it. A
    contact already running at sample 0 has no heel strike; one still
    running at the end has no toe-off.
    """
    t = np.asarray(t, dtype=float)
    fz = np.asarray(fz, dtype=float)
    dt = float(np.median(np.diff(t)))
    contact = _clean(hysteresis_contact(fz, on, off),
                     max(1, int(round(min_stance_s / dt))),
                     max(1, int(round(min_swing_s / dt))))
    n = fz.shape[0]
    hs, to = [], []
    refined = np.zeros(n, dtype=bool)
    last_end = 0
    for s, e in _runs(contact):
        # Walk back from the ON crossing to where loading began and forward
        # from the OFF crossing to where unloading ended, never past the
        # neighbouring contact.
        a = s
        while a > last_end and fz[a - 1] > onset_level:
            a -= 1
        b = e
        while b < n and fz[b] > onset_level:
            b += 1
        refined[a:b] = True
        if a > 0:
            hs.append(a)
        if b < n:
            to.append(b)
        last_end = b
    return LegEvents(np.asarray(hs, dtype=int), np.asarray(to, dtype=int),
                     refined)


def thresholds(grf_left: np.ndarray, grf_right: np.ndarray,
               cfg: SegmentationConfig) -> tuple[float, float, float]:
    """(on, off, onset) levels [N] for a log (see module docstring)."""
    total = np.asarray(grf_left)[:, 1] + np.asarray(grf_right)[:, 1]
    weight = float(np.percentile(total, 95)) if total.size else 0.0
    on = (cfg.on_threshold if cfg.on_threshold is not None
          else max(cfg.min_on_n, cfg.on_fraction * weight))
    off = (cfg.off_threshold if cfg.off_threshold is not None
           else max(cfg.min_off_n, cfg.off_fraction * weight))
    if off >= on:
        off = 0.5 * on
    onset = cfg.onset_level if cfg.onset_level is not None else 0.5 * off
    return float(on), float(off), float(onset)


def segment(log: Mapping[str, np.ndarray],
            config: SegmentationConfig | None = None, **overrides) -> Segmentation:
    """Heel strikes, toe-offs and gait cycles of both legs of ``log``.

    ``log`` needs ``t``, ``grf_left`` and ``grf_right`` (schema in
    :mod:`exo_drake.logs.log_schema`). Keyword ``overrides`` replace
    fields of ``config`` (e.g. ``discard_s=0``).
    """
    cfg = dc.replace(config or SegmentationConfig(), **overrides).validate()
    t = np.asarray(log["t"], dtype=float)
    grf = {"left": np.asarray(log["grf_left"], dtype=float),
           "right": np.asarray(log["grf_right"], dtype=float)}
    on, off, onset = thresholds(grf["left"], grf["right"], cfg)
    events, cycles = {}, []
    t_keep = t[0] + cfg.discard_s
    for leg in LEGS:
        ev = detect_events(t, grf[leg][:, 1], on=on, off=off,
                           onset_level=onset, min_stance_s=cfg.min_stance_s,
                           min_swing_s=cfg.min_swing_s)
        events[leg] = ev
        for a, b in zip(ev.heel_strikes, ev.heel_strikes[1:]):
            if t[a] < t_keep - 1e-12:
                continue
            dur = t[b] - t[a]
            if not cfg.min_cycle_s <= dur <= cfg.max_cycle_s:
                continue
            inside = ev.toe_offs[(ev.toe_offs > a) & (ev.toe_offs < b)]
            if inside.size != 1:
                continue
            cycles.append(Cycle(leg, int(a), int(inside[0]), int(b)))
    cycles.sort(key=lambda c: (c.start, c.leg))
    return Segmentation(t, events, cycles, on, off, onset)
