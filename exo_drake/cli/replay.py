"""`exo-drake replay LOG`: run the controller's estimator offline on an LCM log.

The subject and controller come from ``--scenario`` (default: the
``scenario.yaml`` beside LOG, else the built-in one) and the scenario flags.
Writes to ``--out`` (default ``<LOG folder>/replay``) ``log.npz`` (ground
truth NaN), ``metrics.json`` (``"true"`` and the estimator errors null) and
the plots, ``replay_time_series.png`` always.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from exo_drake.cli.flags import check_channels, check_positive, fail
from exo_drake.cli.resolve import resolve, security_of
from exo_drake.experiments.protocol import figures as plots
from exo_drake.experiments.protocol import replay_figures
from exo_drake.experiments.protocol.trial_analysis import (analyze_trial,
                                                           scenario_meta)
from exo_drake.runs.lockstep import controller_mode_of, scenario_controller
from exo_drake.logs.summary import format_table
from exo_drake.runs.replay import (ReplayError, estimate_only_metrics,
                                   replay_log)
from exo_drake.runs.run_folder import (COMPLETE_NAME, RunFolderError,
                                      mark_complete, save_npz, write_text)
from exo_drake.runs.simulation import compute_metrics
from exo_drake.logs.segmentation import segment


def write_plots(log: dict, out: Path, scenario) -> tuple[list[Path], str]:
    """The plots of a log without ground truth, and a note for the reader:
    always the time series (``replay_time_series.png``: the estimate, the
    motor command and the gait state); with complete gait cycles the
    estimated interaction torque over the gait cycle
    (``interaction_estimate.png``) and the joint angles (Fig. 12,
    ``joint_position.png``); without, the note says which cycles it lacked
    (the heel strikes each leg had)."""
    written = [replay_figures.replay_time_series_figure(log, out / "replay_time_series.png")]
    try:
        meta = scenario_meta(scenario)
    except ValueError as e:  # a condition the paper has no figure of
        return written, f"no gait-cycle plots: {e}"
    experiment, condition = meta.experiment, meta.condition
    # analyze_trial validates against the schema, whose required keys must
    # be finite: zeros stand in for the absent ground truth; only the
    # estimate and the angles are plotted.
    a_log = {k: v for k, v in log.items()}
    a_log["tau_int_true"] = np.zeros_like(log["tau_int_true"])
    a_log["human_joint_torque"] = np.zeros_like(log["human_joint_torque"])
    a = analyze_trial(a_log, meta)
    if a.n_cycles == 0:
        seg = segment(a_log, discard_s=a.discard_s)
        strikes = "; ".join(
            f"{leg} leg {len(ev.heel_strikes)} heel strike(s)"
            + (" at t = " + ", ".join(f"{seg.t[i]:.2f}" for i in ev.heel_strikes)
               + " s" if len(ev.heel_strikes) else "")
            for leg, ev in seg.events.items())
        return written, (
            "no gait-cycle plots: the log has no complete gait cycle (heel "
            "strike to the next heel strike of the same leg, with its toe-off "
            f"between, after the first {a.discard_s:g} s): {strikes}")
    written.append(replay_figures.replay_estimate_figure(
        [a], out / "interaction_estimate.png", experiment=experiment,
        representative=meta.subject))
    if condition in ("simplified", "wecc"):
        written.append(plots.joint_position_figure(
            [a], out / "joint_position.png", representative=meta.subject))
    return written, f"{a.n_cycles} gait cycle(s) plotted"


def run(args: argparse.Namespace) -> int:
    check_channels("replay", args)
    check_positive("replay", "--timeout", args.timeout, upper=10.0)
    log_path = Path(args.log)
    if not log_path.is_file():
        raise fail("replay", f"LOG: {log_path} does not exist")
    if args.scenario is None and (log_path.parent / "scenario.yaml").is_file():
        args.scenario = str(log_path.parent / "scenario.yaml")
        print(f"subject and controller from {args.scenario}")
    auth = security_of("replay", args, optional=True)
    scenario, params = resolve("replay", args)

    out = Path(args.out) if args.out else log_path.parent / "replay"
    wall0 = time.perf_counter()
    try:
        r = replay_log(log_path, params,
                       controller=scenario_controller(scenario, params),
                       auth=auth,
                       status_channel=args.status_channel,
                       command_channel=args.command_channel,
                       timeout=args.timeout,
                       controller_mode=controller_mode_of(scenario.controller.mode))
    except ReplayError as e:
        raise fail("replay", f"LOG: {e}")
    wall = time.perf_counter() - wall0
    log = r.log
    duration = float(log["t"][-1]) if len(log["t"]) else 0.0
    metrics = estimate_only_metrics(compute_metrics(
        scenario, log, realtime_factor=duration / wall if wall > 0 else 0.0,
        duration=duration))
    metrics["replay"] = {
        "source": str(log_path), "status_messages": r.num_status,
        "command_messages": r.num_command, "ticks": r.ticks,
        "status_fault_ticks": int(np.count_nonzero(log["status_fault"])),
        "statuses_ignored": r.statuses_ignored,
        "statuses_rejected": r.statuses_rejected,
        "statuses_skipped_online": r.skipped_online,
        "authenticated": r.authenticated,
        "authentication": (auth.describe() if r.authenticated else
                           "not checked (no --key): a status forged on the "
                           "bus and recorded in the log is replayed as if "
                           "it were the robot's"),
        "commands_matched": r.commands_matched,
        "command_max_abs_diff_nm": r.command_max_abs_diff,
        "commands_note": ("replayed commands compared with the first logged "
                          "command of each controller utime (the tick); the "
                          "watchdog's zero commands are not replayed"),
        "online_answers": r.answers.as_dict(),
    }
    try:
        out.mkdir(parents=True, exist_ok=True)
        (out / COMPLETE_NAME).unlink(missing_ok=True)
        save_npz(out / "log.npz", log)
        write_text(out / "metrics.json", json.dumps(metrics, indent=2))
        figures, note = (([], "") if args.no_plots
                         else write_plots(log, out, scenario))
        mark_complete(out, ["log.npz", "metrics.json",
                            *(Path(p).name for p in figures)])
    except (OSError, RunFolderError) as e:
        raise fail("replay", f"--out: {getattr(e, 'strerror', None) or e}")

    shown = json.loads(json.dumps(metrics), parse_constant=float)
    for joint in (shown.get("interaction_torque_nm_per_kg") or {}).values():
        for c in joint.values():
            c["true"] = math.nan if c["true"] is None else c["true"]
            c["estimated"] = math.nan if c["estimated"] is None else c["estimated"]
    for joint in (shown.get("estimator_error_nm_per_kg") or {}).values():
        for ph in joint:
            joint[ph] = math.nan if joint[ph] is None else joint[ph]
    print(format_table(shown))
    print("(replay: no ground truth, 'true' and |error| are nan)")
    rp = metrics["replay"]
    print(f"{rp['status_messages']} statuses, {rp['command_messages']} "
          f"commands in the log; {rp['ticks']} statuses answered, "
          f"{rp['statuses_ignored']} ignored, status faults in "
          f"{rp['status_fault_ticks']}"
          + (f"; {r.skipped_online} skipped as online" if r.skipped_online
             else ""))
    print(f"statuses: {rp['authentication']}")
    print("online (from the log's timestamps): " + r.answers.summary())
    if r.commands_matched:
        print(f"replayed vs logged commands: {r.commands_matched} matched, "
              f"max |difference| {r.command_max_abs_diff:.3g} Nm")
    else:
        print("replayed vs logged commands: none to compare (no command "
              "in the log)")
    if note:
        print(f"plots: {note}")
    for p in figures:
        print(p)
    print(f"replay folder: {out}")
    return 0
