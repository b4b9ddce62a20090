"""The run summary ``exo-drake simulate`` (and ``sim-hardware``,
``replay``) prints from a run's ``metrics.json`` dict: mean |τ_int| true /
estimated and the estimator error per joint and phase, the torque limit's
ticks and the fault ticks by bit."""

from __future__ import annotations

from exo_drake.ports import format_fault_counts


def format_table(metrics: dict) -> str:
    """Mean |τ_int| true / estimated and estimator error per joint, phase."""
    it = metrics.get("interaction_torque_nm_per_kg")
    lines = [f"{metrics['controller']} / {metrics['mode']} / drive {metrics['drive']}"
             f", subject {metrics['subject']}, {metrics['duration_s']:.1f} s simulated"
             f" at {metrics['realtime_factor']:.2f}x real time"]
    if not it:
        lines.append("(too short for gait metrics)")
        return "\n".join(lines)
    err = metrics["estimator_error_nm_per_kg"]

    def num(x) -> str:  # None: no sample of that phase (e.g. standing, no swing)
        return f"{x:6.3f}" if x is not None else "   n/a"

    lines.append("mean |tau_int| [Nm/kg]   true    estimated   |error|")
    for joint in ("hip", "knee"):
        for phase in ("stance", "swing", "whole"):
            c = it[joint][phase]
            lines.append(f"  {joint:4s} {phase:6s}          {num(c['true'])}    "
                         f"{num(c['estimated'])}      {num(err[joint][phase])}")
    lines.append(f"max |motor torque| {metrics['max_abs_motor_torque_nm']:.1f} Nm"
                 + _saturation_detail(metrics)
                 + f", fault ticks {metrics['faults']}"
                 + _fault_detail(metrics))
    lines.append("true: the simulation's ground truth; estimated: the "
                 "controller's own estimate (WECC's is the whole-body model's,"
                 " the basis of the paper's Table VI)")
    return "\n".join(lines)


def _saturation_detail(metrics: dict) -> str:
    """`` (10 ticks at the limit; at 9 of them the true interaction needed
    more)``: at those the ground-truth transparent command was beyond the
    limit too (``simulation.saturation_counts``)."""
    sat = metrics.get("saturated_ticks")
    if sat is None:
        return ""
    need = metrics.get("saturated_ticks_needed")
    if not sat or need is None:
        return f" ({sat} ticks at the limit)"
    return (f" ({sat} ticks at the limit; at {need} of them the true "
            "interaction needed more)")


def _fault_detail(metrics: dict) -> str:
    """`` (QP_FAILED 6, COMMAND_CLIPPED 8)``: the ticks per fault bit."""
    by_bit = metrics.get("fault_ticks_by_bit")
    return f" ({format_fault_counts(by_bit)})" if metrics.get("faults") \
        and by_bit else ""
