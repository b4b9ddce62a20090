"""Figures of a replayed log (``exo-drake replay``; no ground truth): the
controller's estimate over the gait cycle and every signal over time. The
style and panels are :mod:`exo_drake.experiments.protocol.figures`."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Mapping, Sequence

import numpy as np

from exo_drake.experiments.protocol import style
from exo_drake.experiments.protocol.figures import by_condition, curve_panel
from exo_drake.experiments.protocol.style import (figure_style, new_figure,
                                                  save, torque_label)

if TYPE_CHECKING:  # pragma: no cover
    from exo_drake.experiments.protocol.trial_analysis import TrialAnalysis


def replay_estimate_figure(analyses: Sequence["TrialAnalysis"], path: str | Path,
                           *, experiment: str, representative: str | None
                           ) -> Path:
    """A replayed log's estimate over the gait cycle (no ground truth):
    the controller's own estimate, mean ± SD over cycles, hip and knee."""
    by = by_condition(analyses, experiment, representative)
    with figure_style():
        fig, ax = new_figure(1, 2, (11, 4))
        for j, joint in enumerate(("hip", "knee")):
            curve_panel(ax[0, j], by, ["tau_est"], joint,
                         torque_label("tau_est"))
        ax[0, 0].legend()
        fig.suptitle("Replayed interaction-torque estimate (a hardware log: "
                     "no ground truth), mean ± SD over cycles")
        return save(fig, path)


JOINT_LABELS = ("left hip", "left knee", "right hip", "right knee")


def replay_time_series_figure(log: Mapping[str, np.ndarray], path: str | Path
                              ) -> Path:
    """A replayed (or any) log over time: the controller's estimate of
    τ_int at the four joints [Nm], the motor command [Nm] and the vertical
    GRFs [N] with the gait state; drawn for any length of log."""
    t = np.asarray(log["t"], dtype=float)
    est = np.asarray(log["tau_int_estimate"], dtype=float)[:, 1:]
    cmd = np.asarray(log["motor_torque"], dtype=float)
    with figure_style():
        fig, ax = new_figure(3, 1, (10, 8), sharex=True)
        for k, name in enumerate(JOINT_LABELS):
            ls = "-" if name.startswith("left") else "--"
            c = style.OTHER_COLORS[k % 2]
            ax[0, 0].plot(t, est[:, k], ls=ls, color=c, lw=1.0, label=name)
            ax[1, 0].plot(t, cmd[:, k], ls=ls, color=c, lw=1.0, label=name)
        ax[0, 0].set_ylabel(torque_label("tau_est", per_kg=False))
        ax[1, 0].set_ylabel("motor torque command [Nm]")
        for side, ls in (("grf_left", "-"), ("grf_right", "--")):
            if side in log:
                ax[2, 0].plot(t, np.asarray(log[side])[:, 1], ls=ls,
                              color="k", lw=1.0,
                              label=f"vertical GRF, {side[4:]} foot")
        ax[2, 0].set_ylabel("vertical ground reaction force [N]")
        ax[2, 0].set_xlabel("time [s] (controller clock)")
        if "gait_state" in log:
            g = ax[2, 0].twinx()
            g.step(t, np.asarray(log["gait_state"], dtype=float), where="post",
                   color=style.OTHER_COLORS[2], lw=0.8)
            g.set_yticks([0, 1, 2, 3], ["flight", "left stance",
                                        "right stance", "double stance"])
            g.set_ylim(-0.2, 3.2)
            g.set_ylabel("controller's gait state (Fig. 2)")
            g.grid(False)
        for a in ax[:, 0]:
            a.legend(loc="upper right", ncol=4)
        fig.suptitle("Replayed log over time (no ground truth)")
        return save(fig, path)
