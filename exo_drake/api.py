"""exo_drake from a notebook: a small, stable API over the library.

::

    import exo_drake.api as exo

    wecc = exo.simulate(controller="wecc", duration=20)        # a Run
    simplified = exo.simulate(controller="simplified", duration=20)
    wecc.metrics["interaction_torque_nm_per_kg"]["hip"]["whole"]
    df = wecc.dataframe()            # time-indexed, units in the names
    cycles = wecc.cycles()           # heel strike to heel strike, per leg
    figs = exo.figures([wecc, simplified], "figs")  # Figs. 5, 9, 12, ...
    exo.export(wecc, "wecc_export")  # OpenSim .mot/.sto, cycles.csv/.parquet
    lcm_run = exo.simulate(duration=2, over_lcm=True)
    frames = exo.read_lcm_log(lcm_run.lcm_log)  # {channel: DataFrame}

Everything here calls the code the command line runs (``exo-drake
simulate``, ``sim-hardware --lockstep``, ``experiment``'s report): the
scenario loader with its one-line errors, the run folder (scenario.yaml,
log.npz, metrics.json), the gait segmentation of Section IV-C, the report's
figures, the LCM log reader. The names of this module are the stable
surface; the modules behind it may move.
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
import pandas as pd

from exo_drake.logs.log_schema import load_log
from exo_drake.logs.cycle_tables import window_table
from exo_drake.logs.metrics import auto_discard
from exo_drake.experiments.protocol.trial_analysis import (TrialAnalysis,
                                                           analyze_trial,
                                                           scenario_meta)
from exo_drake.experiments.protocol.export import ExportResult, export_folder
from exo_drake.experiments.protocol.report import write_report
from exo_drake.logs.segmentation import Segmentation, segment
from exo_drake.hardware.interface import COMMAND_CHANNEL, STATUS_CHANNEL
from exo_drake.hardware.lcm_log import read_events
from exo_drake.hardware.lcmtypes import exo_command, exo_status
from exo_drake.runs.lockstep import LCM_LOG_NAME, run_lockstep
from exo_drake.hardware.serializer import decode_message
from exo_drake.runs.simulation import run_simulation
from exo_drake.config import scenario as scenario_config
from exo_drake.config.scenario import DEFAULT_SCENARIO_FILE, Scenario

__all__ = ["Run", "export", "figures", "load_scenario", "log_dataframe",
           "open_run", "read_lcm_log", "simulate", "segment_cycles"]

# Column names of the log's vectors (log_schema) and their units.
_FIVE = ("backpack", "LH", "LK", "RH", "RK")
_FOUR = ("LH", "LK", "RH", "RK")
_HUMAN = {4: _FOUR, 6: ("LH", "LK", "LA", "RH", "RK", "RA")}
_GRF = ("Fx", "Fz")
LOG_UNITS = {
    "q": "rad", "v": "rad/s", "grf_left": "N", "grf_right": "N",
    "tau_int_true": "Nm", "tau_int_estimate": "Nm", "tau_int_desired": "Nm",
    "tau_int_estimate_wb": "Nm", "tau_int_estimate_wb_inertia": "Nm",
    "tau_int_estimate_gamma0": "Nm", "motor_torque": "Nm",
    "joint_torque_measured": "Nm", "human_joint_torque": "Nm",
    "human_q": "rad", "qdd_command": "rad/s^2", "gait_state": "",
    "alpha": "", "gamma": "", "fault": "", "tau_int_joint_true": "Nm",
}
# Keys whose components have different units: part names and units.
_MIXED = {"tau_int_fly_true": (("Fx", "Fz") + _FIVE,
                               ("N", "N", "Nm", "Nm", "Nm", "Nm", "Nm"))}
LCM_UNITS = {
    "utime": "us", "joint_position": "rad", "joint_velocity": "rad/s",
    "joint_torque": "Nm", "backpack_pitch": "rad", "backpack_rate": "rad/s",
    "grf_left": "N", "grf_right": "N", "motor_torque": "Nm",
}
_LCM_TYPES = {STATUS_CHANNEL: exo_status, COMMAND_CHANNEL: exo_command}


def _column(name: str, unit: str) -> str:
    return f"{name} [{unit}]" if unit else name


def _parts(key: str, cols: int) -> Sequence[str]:
    if key.startswith("grf_"):
        return _GRF
    if key.startswith("human_"):
        return _HUMAN.get(cols, tuple(str(i) for i in range(cols)))
    return {5: _FIVE, 4: _FOUR}.get(cols, tuple(str(i) for i in range(cols)))


def load_scenario(path: str | Path | None = None, *,
                  overrides: Iterable[str] = (), **fields: Any) -> Scenario:
    """The scenario of ``path`` (default: models/scenarios/default.yaml)
    with ``overrides`` (``"sensors.torque_noise_std=0.2"``, as ``--set``)
    and then top-level ``fields`` (``controller="simplified"``,
    ``duration=20``, ``drive="no-drive"``). Bad input raises
    :class:`~exo_drake.config.scenario.ScenarioError` (one line naming
    the field)."""
    items = list(overrides) + [f"{k}={v!r}" if not isinstance(v, str)
                               else f"{k}={v}" for k, v in fields.items()]
    return scenario_config.load_scenario(path or DEFAULT_SCENARIO_FILE, items)


class Run:
    """A run folder (``exo-drake simulate``'s): its scenario, metrics, log."""

    def __init__(self, folder: str | Path):
        self.folder = Path(folder)
        if not (self.folder / "log.npz").is_file():
            raise FileNotFoundError(f"{self.folder}: no log.npz (not a run "
                                    "folder, or the run has not finished)")
        self._log: dict | None = None

    def __repr__(self) -> str:
        m = self.metrics
        return (f"Run({str(self.folder)!r}: {m.get('controller')}/"
                f"{m.get('mode')}, drive {m.get('drive')}, "
                f"{m.get('duration_s', 0):.1f} s)")

    @property
    def metrics(self) -> dict:
        """metrics.json (the schema of ``exo-drake simulate``)."""
        return json.loads((self.folder / "metrics.json").read_text())

    @property
    def scenario(self) -> Scenario:
        return scenario_config.load_scenario(self.folder / "scenario.yaml",
                                             recorded=True)

    @property
    def log(self) -> dict[str, np.ndarray]:
        """log.npz as a dict of arrays (:mod:`exo_drake.logs.log_schema`)."""
        if self._log is None:
            self._log = load_log(self.folder / "log.npz")
        return self._log

    @property
    def lcm_log(self) -> Path | None:
        """The recorded LCM traffic (``simulate(over_lcm=True)``), if any."""
        p = self.folder / LCM_LOG_NAME
        return p if p.is_file() else None

    def dataframe(self) -> pd.DataFrame:
        """:func:`log_dataframe` of this run's log."""
        return log_dataframe(self.log)

    def cycles(self) -> Segmentation:
        """:func:`segment_cycles` of this run's log."""
        return segment_cycles(self.log)

    def windows(self) -> pd.DataFrame:
        """Per gait cycle, joint and window (initial double stance, single
        stance, terminal double stance, swing): mean |true|, |estimated|,
        |felt| and |whole-body estimate| [Nm/kg] and the person's mean
        |net force| on the exo, horizontal and vertical [N/kg]
        (:func:`exo_drake.logs.metrics.window_table`)."""
        return window_table(self.log, self.scenario.subject.body_mass,
                            self.cycles())

    def export(self, out: str | Path) -> ExportResult:
        """:func:`export` of this run."""
        return export(self, out)

    def analysis(self) -> TrialAnalysis:
        """The per-trial tables and gait-cycle curves of the report."""
        sc = self.scenario
        return analyze_trial(self.log, scenario_meta(sc))


def open_run(folder: str | Path) -> Run:
    """A finished run folder (of ``exo-drake simulate``, ``sim-hardware
    --lockstep`` or an experiment's trial)."""
    return Run(folder)


def simulate(scenario: Scenario | str | Path | None = None, *,
             out: str | Path | None = None, overwrite: bool = False,
             over_lcm: bool = False, progress: bool = False,
             controller_form: str | None = None, **fields: Any) -> Run:
    """Run a scenario headless into the run folder ``out`` (default: a new
    temporary folder) and return it as a :class:`Run`.

    ``scenario``: a :class:`Scenario`, a YAML path or ``None`` (default
    scenario); ``fields`` override its top-level fields (``controller=
    "wecc" | "simplified" | "none"``, ``mode="transparent" | "haptic"``,
    ``drive="on" | "no-drive"``, ``duration=`` seconds, ...; only with a
    path or ``None``; the shorthands of :mod:`exo_drake.config.scenario`).
    ``over_lcm``: the simulated exo and the hardware controller over
    memq:// LCM in lockstep, as ``exo-drake sim-hardware --lockstep``,
    recording the traffic to ``Run.lcm_log``. ``controller_form``:
    ``"fused"`` (default) or ``"diagram"``, the ``controller.form``
    override (only with a path or ``None``)."""
    if controller_form is not None:
        fields["controller.form"] = controller_form
    if isinstance(scenario, Scenario):
        if fields:
            raise TypeError("simulate: fields override a scenario file or "
                            "the default, not a Scenario object (use "
                            "dataclasses.replace)")
        sc = scenario
    else:
        sc = load_scenario(scenario, **fields)
    folder = Path(out) if out is not None else Path(
        tempfile.mkdtemp(prefix=f"exo_drake-{sc.controller_name}-"))
    if over_lcm:
        run_lockstep(sc, out_dir=folder, progress=progress,
                     overwrite=overwrite)
    else:
        run_simulation(sc, out_dir=folder, progress=progress,
                       overwrite=overwrite)
    return Run(folder)


def log_dataframe(log: Mapping[str, np.ndarray]) -> pd.DataFrame:
    """A log (dict of arrays) as a DataFrame indexed by time ``t [s]``, one
    column per component with its unit in the name (``q_LH [rad]``,
    ``grf_left_Fz [N]``, ``tau_int_estimate_RK [Nm]``, ``gait_state``);
    ``df.attrs["units"]`` maps every column to its unit."""
    t = np.asarray(log["t"], dtype=float)
    cols: dict[str, np.ndarray] = {}
    units: dict[str, str] = {}
    for key, a in log.items():
        a = np.asarray(a)
        if key == "t" or a.shape[:1] != t.shape:
            continue
        unit = LOG_UNITS.get(key, "")
        if a.ndim == 1:
            cols[_column(key, unit)] = a
            units[_column(key, unit)] = unit
            continue
        parts, part_units = _MIXED.get(key, (_parts(key, a.shape[1]),
                                             (unit,) * a.shape[1]))
        for i, (part, u) in enumerate(zip(parts, part_units)):
            name = _column(f"{key}_{part}", u)
            cols[name] = a[:, i]
            units[name] = u
    df = pd.DataFrame(cols, index=pd.Index(t, name="t [s]"))
    df.attrs["units"] = units
    return df


def segment_cycles(log: Mapping[str, np.ndarray], *,
                   discard_s: float | None = None) -> Segmentation:
    """Heel strikes, toe-offs and gait cycles of both legs (Section IV-C,
    :func:`exo_drake.logs.segmentation.segment`); ``discard_s`` seconds
    at the start are left out (default: 5 s for runs of at least 10 s, else
    none). ``Segmentation.cycles`` holds sample indices into the log."""
    t = np.asarray(log["t"], dtype=float)
    d = auto_discard(t) if discard_s is None else float(discard_s)
    return segment(log, discard_s=d)


def figures(runs: Sequence[Run | str | Path], out: str | Path, *,
            title: str = "exo_drake runs") -> dict[str, Path]:
    """The paper's figures of ``runs`` (run folders or :class:`Run`) in
    ``out``, drawn as ``exo-drake experiment`` draws them (its report.md
    and results.json are written beside them): Fig. 5 (transparency
    interaction torques), 9 (hip power), 10 (if the estimate with γ = 0
    was logged), 7 and 8 (haptic runs), 12 (joint angles). Returns
    ``{"fig5": path, ...}``."""
    analyses = [(r if isinstance(r, Run) else Run(r)).analysis() for r in runs]
    res = write_report(out, analyses, title=title)
    return {k: Path(out) / v for k, v in res["files"].items()
            if k.startswith("fig")}


def export(folder: Run | str | Path, out: str | Path) -> ExportResult:
    """A run folder, or every trial of an experiment's folder, in formats
    other tools read, as ``exo-drake export`` writes them: OpenSim
    ``<name>_coordinates.mot`` (the person's and the exo's coordinates,
    degrees) and ``<name>_interaction_torques.sto`` (true, felt, estimated,
    paper's basis, N m) per run, and the tidy per-cycle table
    ``cycles.csv``/``cycles.parquet`` (``result.table``: one row per cycle,
    leg, joint, phase, condition, subject and trial)."""
    return export_folder(folder.folder if isinstance(folder, Run) else folder,
                         out)


def read_lcm_log(path: str | Path, channels: Iterable[str] | None = None
                 ) -> dict[str, pd.DataFrame]:
    """An LCM log (``lcm-logger``'s or ``Run.lcm_log``) as one DataFrame
    per channel of a known type (``EXO_STATUS``, ``EXO_COMMAND``), indexed
    by the receive time ``t [s]`` from the first event, one column per
    field component with its unit (``joint_position_LH [rad]``,
    ``motor_torque_RK [Nm]``, ``fault_bits``; not the message ``tag``);
    other channels are left out. Corrupt regions of the file are skipped (hardware/lcm_log.py)."""
    wanted = [c for c in (channels or _LCM_TYPES) if c in _LCM_TYPES]
    events = read_events(path, wanted)
    t0 = events[0].timestamp if events else 0
    frames = {}
    for channel in wanted:
        lcm_type = _LCM_TYPES[channel]
        rows, times = [], []
        for e in events:
            if e.channel != channel:
                continue
            m = decode_message(e.data, lcm_type)
            if not isinstance(m, lcm_type):
                continue
            row = {}
            for field, dims in zip(getattr(lcm_type, "__slots__"),
                                   getattr(lcm_type, "__dimensions__")):
                if field == "tag":  # the HMAC (hardware/auth.py), no signal
                    continue
                unit = LCM_UNITS.get(field, "")
                value = getattr(m, field)
                if dims is None:
                    row[_column(field, unit)] = value
                    continue
                parts = _GRF if field.startswith("grf_") else _FOUR
                for part, x in zip(parts, value):
                    row[_column(f"{field}_{part}", unit)] = x
            rows.append(row)
            times.append((e.timestamp - t0) * 1e-6)
        frames[channel] = pd.DataFrame(rows, index=pd.Index(times,
                                                            name="t [s]"))
    return frames
