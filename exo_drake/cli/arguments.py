"""The flags of every subcommand: ``HELP[module]`` (one line) and a
function named after the command's module that adds its flags.

Built for every ``--help``, so the standard library, the shared flag
groups (:mod:`exo_drake.cli.flags`) and the port contract only; the
command modules themselves (``cli/<module>.py``, the code that runs) are
imported by :mod:`exo_drake.cli.main` only when their command runs.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from exo_drake.cli.flags import (PARAMS_FILE, SCENARIO_FILE, X2_FILE,
                                 add_cluster_flags, add_controller_flags,
                                 add_lcm_flags, add_noise_flag,
                                 add_progress_flags, add_run_folder_flags,
                                 add_scenario_flags, add_security_flags,
                                 add_x2_flags)
from exo_drake.experiments.friction.csv_log import CSV_COLUMNS_DOC
from exo_drake.ports import (DIAGNOSTICS_CHANNEL, MESHCAT_HOST,
                             X2_ROBOT_CHANNEL)

HELP = {
    "simulate": "simulate a person walking on a treadmill in the exo "
                "(default: WECC transparency)",
    "experiment": "run the paper's experiments (transparency, haptic "
                  "rendering, friction identification) and write report.md, "
                  "results.json and figures",
    "sweep": "sweep scenario or parameter fields over a grid or a random "
             "sample (each point a trial, on a local Dask cluster or "
             "--scheduler) into results.csv, a figure per field and "
             "report.md; a rerun resumes",
    "tune": "lower each virtual mass of Table IV by bisection until the "
            "simulated walk of any subject becomes unstable (Section III-B's "
            "rule), on a local Dask cluster or --scheduler; report.md, "
            "tune_result.json, fig_boundary.png; a rerun resumes",
    "diagrams": "write the system Diagrams' Graphviz graphs (.dot, .svg) to "
                "diagrams/: controllers, hardware interface, simulated exo "
                "over LCM, simulation",
    "hardware": "run the controller Diagram against the exo over LCM, in "
                "real time",
    "sim_hardware": "simulate the exo over LCM (real time, for `exo-drake "
                    "hardware`), or with --lockstep run both sides in one "
                    "process",
    "replay": "replay an LCM log (exo_status/exo_command) through the "
              "controller offline: estimated interaction torques, metrics "
              "and plots",
    "kernels": "compile the numeric kernels ahead of time into one module "
               "(once per state of the sources), so simulations and "
               "experiment workers load them without numba; or show which "
               "kind a process would use",
    "keygen": "write a new key file for authenticating the LCM messages "
              "between the controller and the robot side (mode 0600)",
    "bench": "benchmark the controller ticks, the closed-loop real-time "
             "factor, a trial's peak memory, a new worker's start (kernels "
             "cached / compiled) and the protocol's projected wall time; "
             "write bench.json",
    "export": "write a run's or an experiment's trials as OpenSim .mot/.sto "
              "and a tidy per-cycle table (CSV and Parquet)",
    "x2_bridge": "CANopen bridge of a real X2 (or of sim-x2-can) to the "
                 "controller's LCM",
    "sim_x2_can": "simulate the X2 on a simulated CAN network (for "
                  "x2-bridge)",
    "dynamics": "print M, b, g of the single-stance whole-body model (eq. 1) "
                "and the free-ankle Jacobian (eq. 16) at a posture and "
                "velocity",
}
EXPERIMENT_CHOICES = ("transparency", "haptic", "friction", "all")
DIAGRAMS_OUT = Path("diagrams")   # relative to the working directory
_PARAMS_HELP = f"parameter YAML (default: {PARAMS_FILE})"


def _floats(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated numbers, e.g. 7.5,10,12.5,15; got {text!r}")


def _names(text: str) -> tuple[str, ...]:
    """Comma-separated names (checked where the config is made)."""
    return tuple(x.strip() for x in text.split(",") if x.strip())


def simulate(p: argparse.ArgumentParser) -> None:
    add_scenario_flags(p, duration_help="simulated seconds (scenario default 10)")
    add_run_folder_flags(p, out_help="run folder (default: runs/<date>-"
                                     "<controller>-<mode>); refused if it "
                                     "already holds a run",
                         overwrite_help="replace the run already in --out")
    p.add_argument("--meshcat", action="store_true",
                   help="show the run live in Meshcat (prints the URL) and "
                        "keep serving it, the recording playable, until "
                        "Ctrl-C")
    p.add_argument("--meshcat-host", default=MESHCAT_HOST, metavar="HOST",
                   help="address Meshcat listens on (default localhost: "
                        "this machine only; 0.0.0.0 opens it to the network)")
    p.add_argument("--meshcat-port", type=int, metavar="PORT",
                   help="Meshcat's port (default: the first free one from "
                        "7000)")
    p.add_argument("--record", metavar="FILE.html",
                   help="save a self-contained Meshcat replay (the exo, the "
                        "person, the treadmill, cuff and ground force "
                        "arrows, the interaction torque's colour)")
    add_progress_flags(p)


def experiment(p: argparse.ArgumentParser) -> None:
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.epilog = ("friction --from-log FILE.csv, the columns:\n"
                + CSV_COLUMNS_DOC
                + "A CSV whose header has CORC's columns (time, "
                  "JointPositions_1..4, JointVelocities_1..4, "
                  "DesiredJointTorques_1..4; BackPackAngle, "
                  "GroundReactionForces_1..2 if present) is read as CORC's "
                  "own X2 log (docs/x2.md).\n")
    p.add_argument("experiment", nargs="+", choices=EXPERIMENT_CHOICES,
                   help="which protocol(s): transparency (Table VI), haptic "
                        "(Table VIII), friction (Table III) or all")
    add_run_folder_flags(p, required=True,
                         out_help="output folder: report.md, results.json, "
                                  "fig*.png and trials/<experiment>/"
                                  "<condition>/<subject>/trial<k>/",
                         overwrite_help="replace the report and the trials "
                                        "already in --out (refused otherwise)")
    p.add_argument("--conditions", type=_names, default=None,
                   metavar="NAME,..",
                   help="the walking conditions to run, of no-drive, "
                        "simplified, wecc, wecc-closed-chain (default: all "
                        "of them; the paper's protocol alone: "
                        "no-drive,simplified,wecc)")
    p.add_argument("--subjects", type=int, default=3, metavar="N",
                   help="1..3 simulated subjects, in the order mean, light, "
                        "heavy (models/subjects.yaml; default 3)")
    p.add_argument("--trials", type=int, default=3, metavar="N",
                   help="trials per condition and subject, >= 1 (default 3)")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="seconds per trial (default 65 as Section IV-A; the "
                        "first 5 s are discarded; trials shorter than 10 s "
                        "discard only the first 1 s)")
    add_cluster_flags(p)
    add_noise_flag(p)
    p.add_argument("--statistics", choices=("trial", "cycle"), default="trial",
                   help="sample unit of the ANOVA and Tukey tests: per-trial "
                        "means (default) or every cycle pooled as in the "
                        "paper (pseudo-replication)")
    p.add_argument("--seed", type=int, default=0, metavar="S",
                   help="base seed; each trial's seed is derived from it "
                        "(default 0)")
    add_scenario_flags(p, duration_help=None, controller=False, drive=False,
                       set_help="scenario override for every trial, e.g. "
                                "--set cuffs.thigh.stiffness=5000 (repeatable; "
                                "not the fields the conditions, --subjects, "
                                "--seed, --duration and --noise set)")
    p.add_argument("--discard", type=float, default=None, metavar="S",
                   help="seconds discarded at the start of each trial "
                        "(default 5, or 1 for trials shorter than 10 s)")
    p.add_argument("--friction-amplitudes", type=_floats, default=None,
                   metavar="A,B,..", help="chirp amplitudes [Nm] (default "
                                          "7.5,10,12.5,15 as Section II-C)")
    p.add_argument("--friction-period", type=float, default=None, metavar="T",
                   help="chirp length T of eq. 12 [s] (default 60)")
    p.add_argument("--report-only", action="store_true",
                   help="simulate nothing: re-analyse the run folders already "
                        "under --out (same flags as the run) and rewrite the "
                        "report, e.g. after a change to the analysis")
    add_progress_flags(p)
    p.add_argument("--record", action="store_true",
                   help="save one trial's Meshcat replay (the first WECC "
                        "trial of the first subject): trials/.../replay.html")
    p.add_argument("--from-log", metavar="FILE",
                   help="friction only: identify c0, c1 (eq. 14) from your own "
                        "recording of the hung exo instead of simulating the "
                        "rig -- a CSV with the documented columns, CORC's own "
                        "X2 CSV log (spdlogs/<robot>/*.csv, read by its "
                        "header) or an LCM log of EXO_STATUS and EXO_COMMAND "
                        "(lcm-logger)")
    p.add_argument("--x2-config", metavar="FILE",
                   help="with --from-log of a CORC log: the X2 network config "
                        "whose conventions give the signs and offsets "
                        f"(default {X2_FILE})")
    p.add_argument("--params", metavar="FILE",
                   help=f"with --from-log: the exo's parameter YAML (link "
                        f"lengths, inertias; default {PARAMS_FILE})")
    p.add_argument("--force", action="store_true",
                   help="with --from-log: identify even a recording that is "
                        "not a hung-exo chirp or gives implausible "
                        "coefficients, with a loud warning")


def sweep(p: argparse.ArgumentParser) -> None:
    add_run_folder_flags(p, required=True,
                         out_help="sweep folder: results.csv, report.md, "
                                  "fig_<field>.png, sweep.json and points/"
                                  "<field=value,...>/seed<k>/; the same "
                                  "command again resumes into it",
                         overwrite_help="discard a sweep already in --out "
                                        "and run every point again")
    p.add_argument("--grid", action="append", default=[], metavar="SPEC",
                   help="a swept field: FIELD=LO:HI:N (N evenly spaced "
                        "values) or FIELD=V1,V2,..; FIELD a --set key (e.g. "
                        "cuffs.thigh.stiffness, person.joint_stiffness) or "
                        "params.<exo parameter> (e.g. "
                        "params.virtual_mass_single.thigh); repeatable: the "
                        "points are the product")
    p.add_argument("--random", action="append", default=[], metavar="SPEC",
                   help="a randomly sampled field: FIELD=LO:HI (uniform; "
                        "repeatable, drawn together --samples times)")
    p.add_argument("--samples", type=int, default=None, metavar="N",
                   help="with --random: number of random points")
    p.add_argument("--seed", type=int, default=0, metavar="S",
                   help="seed of the random sample and base of the trials' "
                        "seeds (default 0)")
    p.add_argument("--seeds", type=int, default=1, metavar="N",
                   help="trials per point, each with its own sensor-noise "
                        "seed, the same seeds at every point (default 1)")
    add_scenario_flags(p, duration_help="seconds per trial (default 10)",
                       drive=False, controller=False,
                       set_help="fixed override for every trial, as "
                                "`simulate --set` (params.<field>=VALUE for "
                                "an exo parameter); repeatable")
    add_controller_flags(p, form=False, whose="of every trial ")
    add_noise_flag(p)
    p.add_argument("--protocol", choices=("transparency", "haptic"),
                   help="at every point run the paper's protocol (all its "
                        "conditions on --subjects subjects x --seeds trials, "
                        "as `experiment`) instead of one trial; results.csv "
                        "then has Table VI/VIII's cells per point and "
                        "condition on the paper's basis and in ground truth")
    p.add_argument("--subjects", type=int, default=1, metavar="N",
                   help="with --protocol: 1..3 subjects (mean, light, heavy; "
                        "default 1)")
    add_cluster_flags(p)
    add_progress_flags(p)


def tune(p: argparse.ArgumentParser) -> None:
    add_run_folder_flags(p, required=True,
                         out_help="tuning folder: report.md, tune_result.json, "
                                  "results.csv, fig_boundary.png, tune.json "
                                  "and points/<point>/<subject>/; the same "
                                  "command again resumes into it",
                         overwrite_help="discard a tuning already in --out "
                                        "and run again")
    p.add_argument("--mass", dest="masses", action="append", default=None,
                   metavar="MASS",
                   help="a virtual mass of Table IV to tune, single.backpack "
                        "... double.shank (single/double stance x backpack, "
                        "thigh, shank; repeatable; default all six)")
    p.add_argument("--subjects", default="light,mean,heavy", metavar="NAMES",
                   help="comma-separated subjects of models/subjects.yaml; a "
                        "mass is stable when every one walks stably (default "
                        "light,mean,heavy)")
    p.add_argument("--lowest", type=float, default=0.1, metavar="X",
                   help="lowest scale of Table IV tried, in [0.01, 0.9] "
                        "(default 0.1)")
    p.add_argument("--steps", type=int, default=4, metavar="N",
                   help="bisection steps after the first bracket, 1..12; "
                        "each halves the bracket in log scale (default 4: "
                        "within 16 %% from 0.1x)")
    p.add_argument("--margin", type=float, default=1.25, metavar="X",
                   help="tuned mass = lowest stable x this, in [1, 3], at "
                        "most Table IV (default 1.25)")
    add_scenario_flags(p, duration_help="seconds per walk, in [3, 600] "
                                        "(default 10)",
                       controller=False, drive=False,
                       set_help="fixed override for every walk, as `simulate "
                                "--set` (params.<field>=VALUE for an exo "
                                "parameter; not the virtual masses); "
                                "repeatable")
    add_noise_flag(p)
    p.add_argument("--seed", type=int, default=0, metavar="S",
                   help="base of the walks' sensor-noise seeds (default 0)")
    add_cluster_flags(p)
    add_progress_flags(p)


def diagrams(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=Path, default=DIAGRAMS_OUT,
                   help=f"output folder (default: {DIAGRAMS_OUT})")
    p.add_argument("--params", help=_PARAMS_HELP)
    p.add_argument("--max-depth", type=int, default=1,
                   help="Graphviz nesting depth (default: 1, the Diagram's "
                        "own subsystems)")
    p.add_argument("--only", nargs="+", metavar="NAME",
                   help="export only these diagrams (wecc_controller, "
                        "hardware, ...; a wrong name lists them)")
    p.add_argument("--no-svg", action="store_true", help="write .dot only")


def hardware(p: argparse.ArgumentParser) -> None:
    add_lcm_flags(p)
    add_security_flags(p)
    add_scenario_flags(p, duration_help="stop after S seconds (default: run "
                                        "until Ctrl-C)")
    p.add_argument("--timeout", type=float, metavar="S",
                   help="status timeout of the decoder (controller clock; "
                        "default 3 control periods)")
    p.add_argument("--watchdog", type=float, metavar="S",
                   help="wall-clock silence after which the zero command is "
                        "sent (default: --timeout)")
    p.add_argument("--diagnostics-channel", default=DIAGNOSTICS_CHANNEL,
                   metavar="NAME",
                   help="publish each tick's exo_diagnostics (interaction "
                        "torque estimate and target, accelerations, gait "
                        "state, alpha, gamma, QP failed, fault bits) on NAME "
                        f"(default {DIAGNOSTICS_CHANNEL}; on by default)")
    p.add_argument("--no-diagnostics", action="store_true",
                   help="do not publish exo_diagnostics")
    p.add_argument("--log", metavar="FILE.npz",
                   help="write the controller's signals of every tick "
                        "(estimate, commands, gait state, decoder state; "
                        "the signals `replay` recomputes offline) to "
                        "FILE.npz when the loop stops")
    p.add_argument("--timing", action="store_true",
                   help="print the loop timing: status-to-command latency "
                        "(from the receive and publish times), statuses "
                        "answered once / twice / never, compute per tick")


def sim_hardware(p: argparse.ArgumentParser) -> None:
    add_lcm_flags(p)
    add_scenario_flags(p, duration_help="simulated seconds (scenario default 10)")
    add_security_flags(p)
    p.add_argument("--lockstep", action="store_true",
                   help="run the simulated exo and the hardware controller "
                        "in one process over memq://, tick by tick")
    p.add_argument("--realtime", action="store_true",
                   help="--lockstep: pace the loop to the wall clock")
    add_run_folder_flags(p, out_help="--lockstep run folder (default: runs/"
                                     "<date>-lcm-<controller>-<mode>)",
                         overwrite_help="--lockstep: replace the run already "
                                        "in --out")
    p.add_argument("--no-lcm-log", action="store_true",
                   help="--lockstep: do not write exo.lcmlog")
    p.add_argument("--timeout", type=float, metavar="S",
                   help="robot-side command watchdog (default 3 control "
                        "periods)")
    p.add_argument("--no-robot-limits", action="store_true",
                   help="turn off the robot side's shutdowns (4.5 rad/s, "
                        "100 Nm drive torque, e-stop) and joint position "
                        "limits (on by default, as on the X2)")
    p.add_argument("--timing", action="store_true",
                   help="print the loop timing (wall time per tick, "
                        "lateness, overruns)")
    p.add_argument("--progress", action="store_true",
                   help="--lockstep: show a progress bar")
    p.add_argument("--command-wait", type=float, metavar="S",
                   help="how long the robot waits for the answer to a "
                        "status before its latch (default 0.8 control "
                        "periods)")
    p.add_argument("--wait-controller", type=float, metavar="S",
                   help="two processes: wait at most S s for the "
                        "controller's ready (exo_ready on EXO_READY) before "
                        "streaming statuses, then warn once and stream "
                        "anyway (default: wait until it is ready; 0: do not "
                        "wait)")
    g = p.add_argument_group("status timing faults (two processes only)")
    g.add_argument("--status-jitter", type=float, default=0.0, metavar="S",
                   help="delay each status by a uniform [0, S] s")
    g.add_argument("--status-late", type=float, default=0.0, metavar="P",
                   help="probability that a status is late by --status-late-by")
    g.add_argument("--status-late-by", type=float, default=0.01, metavar="S",
                   help="extra delay of a late status (default 0.01 s: "
                        "overtaken by the next ones)")
    g.add_argument("--status-drop", type=float, default=0.0, metavar="P",
                   help="probability that a status is dropped")
    g.add_argument("--status-duplicate", type=float, default=0.0,
                   metavar="P", help="probability that a status is sent twice")
    g.add_argument("--clock-drift", type=float, default=0.0, metavar="X",
                   help="the robot clock runs at 1+X of the wall clock")
    g.add_argument("--fault-seed", type=int, default=0, metavar="N",
                   help="seed of the fault draws")


def replay(p: argparse.ArgumentParser) -> None:
    p.add_argument("log", metavar="LOG", help="LCM event log (lcm-logger format)")
    p.add_argument("--out", metavar="DIR",
                   help="output folder (default: <LOG folder>/replay)")
    add_lcm_flags(p, url=False)
    add_security_flags(p, optional=True)
    add_scenario_flags(p, duration_help=None,
                       set_help="override a scenario field, e.g. --set "
                                "subject=light (repeatable; default "
                                f"scenario: LOG's folder's scenario.yaml, "
                                f"else {SCENARIO_FILE})")
    p.add_argument("--timeout", type=float, metavar="S",
                   help="status watchdog of the replayed controller "
                        "(default 3 control periods)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")


def kernels(p: argparse.ArgumentParser) -> None:
    p.add_argument("action", choices=("build", "status"),
                   help="build: compile the module unless it exists (about "
                        "2 min); status: where it is and which kernels "
                        "($EXO_DRAKE_KERNELS: auto, jit or aot) a process "
                        "runs")
    p.add_argument("--force", action="store_true",
                   help="build again even if the module exists")


def keygen(p: argparse.ArgumentParser) -> None:
    p.add_argument("file", metavar="FILE",
                   help="the key file to create (must not exist)")


def bench(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=Path, default=Path("bench"),
                   help="folder for bench.json (default: ./bench)")
    p.add_argument("--ticks", type=int, default=None,
                   help="ticks of the recorded stream per controller "
                        "(default 6000; --quick 400)")
    p.add_argument("--sim-duration", type=float, default=None,
                   help="simulated seconds per real-time-factor run "
                        "(default 10; --quick 0.5)")
    p.add_argument("--rounds", type=int, default=None,
                   help="interleaved rounds of the real-time factors (bare "
                        "plant, WECC, no controller); the round with the "
                        "median ratio is reported (default 3; --quick 1)")
    p.add_argument("--rss-duration", type=float, default=None,
                   help="simulated seconds of the peak-memory trial "
                        "(default 65; --quick 1)")
    p.add_argument("--quick", action="store_true",
                   help="short durations, no cold-cache worker start (a "
                        "smoke test, not a measurement)")
    p.add_argument("--params", help=_PARAMS_HELP)


def dynamics(p: argparse.ArgumentParser) -> None:
    p.add_argument("--params", help=_PARAMS_HELP)
    p.add_argument("--side", choices=("left", "right"), default="left",
                   help="stance side (default: left)")
    p.add_argument("--q", type=float, nargs=5,
                   metavar=("TH0", "LH", "LK", "RH", "RK"), default=[0.0] * 5,
                   help="posture [rad] (default: standing)")
    p.add_argument("--v", type=float, nargs=5,
                   metavar=("W0", "LH", "LK", "RH", "RK"), default=[0.0] * 5,
                   help="velocity [rad/s] (default: at rest, so b = 0)")


def export(p: argparse.ArgumentParser) -> None:
    p.add_argument("folder", metavar="FOLDER",
                   help="a run folder (simulate, sim-hardware --lockstep) or "
                        "an experiment's --out folder (its trials/)")
    p.add_argument("--out", metavar="DIR",
                   help="output folder (default: FOLDER/export)")


def x2_bridge(p: argparse.ArgumentParser) -> None:
    add_lcm_flags(p)
    add_security_flags(p)
    add_x2_flags(p)
    p.add_argument("--robot-channel", default=X2_ROBOT_CHANNEL, metavar="NAME",
                   help="robot-side state and faults (default "
                        f"{X2_ROBOT_CHANNEL})")
    p.add_argument("--params", metavar="FILE",
                   help=f"exo parameters (limits, control period; default "
                        f"{PARAMS_FILE})")
    p.add_argument("--duration", type=float, default=3600.0, metavar="S",
                   help="seconds of status time after the drives are enabled "
                        "(default 3600; Ctrl-C stops too)")
    p.add_argument("--paced", action="store_true",
                   help="for sim-x2-can: the next SYNC when the simulated robot "
                        "has answered and the period has passed (not for a "
                        "robot)")
    p.add_argument("--paced-timeout", type=float, default=5.0, metavar="S",
                   help="--paced: longest wait for the robot's answer")
    p.add_argument("--command-wait", type=float, metavar="S",
                   help="wait for the controller's answer (default 0.8 "
                        "period; --paced 1 s)")
    p.add_argument("--zero-gauges", action="store_true",
                   help="zero the strain gauges and ground sensors at start "
                        "(the exo hanging, as CORC's calibrateForceSensors)")
    p.add_argument("--timeout", type=float, metavar="S",
                   help="the gate's command watchdog (default 3 periods)")
    p.add_argument("--no-robot-limits", action="store_true",
                   help="turn off the gate's shutdowns and joint limits")
    p.add_argument("--timing", action="store_true",
                   help="print SYNC-to-torque latency and CPU per SYNC")


def sim_x2_can(p: argparse.ArgumentParser) -> None:
    add_x2_flags(p)
    add_scenario_flags(p, duration_help="station seconds after the drives "
                                        "are enabled (scenario default 10)")
    p.add_argument("--fault", action="append", default=[],
                   metavar="KIND[:NODE]@START[+DURATION]",
                   help="switch a fault on at START s of station time (for "
                        "DURATION s): heartbeat, emcy, drop, late (a node), "
                        "bus-off, dead-man, e-stop (repeatable)")
    p.add_argument("--log", metavar="FILE.npz",
                   help="write the torques the drives applied, per tick")
    p.add_argument("--idle-timeout", type=float, default=60.0, metavar="S",
                   help="stop after S s of wall time without a SYNC")
