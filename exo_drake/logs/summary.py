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

    felt = metrics.get("felt_nm_per_kg")
    lines.append("mean |tau_int| [Nm/kg]   true    estimated   |error|"
                 + ("     felt" if felt else ""))
    for joint in ("hip", "knee"):
        for phase in ("stance", "swing", "whole"):
            c = it[joint][phase]
            lines.append(f"  {joint:4s} {phase:6s}          {num(c['true'])}    "
                         f"{num(c['estimated'])}      {num(err[joint][phase])}"
                         + (f"    {num(felt[joint][phase])}" if felt else ""))
    lines += _window_lines(metrics, num)
    lines.append(f"max |motor torque| {metrics['max_abs_motor_torque_nm']:.1f} Nm"
                 + _saturation_detail(metrics)
                 + f", fault ticks {metrics['faults']}"
                 + _fault_detail(metrics))
    lines.append("true: the simulation's ground truth; estimated: the "
                 "controller's own estimate (WECC's is the whole-body model's,"
                 " the basis of the paper's Table VI)")
    if felt:
        lines.append("felt: the moment of the person's wrenches about each "
                     "exo joint; true (stance coordinates) = felt minus the "
                     "moment of the person's net force about the stance ankle")
    return "\n".join(lines)


_WINDOW_NAMES = {"initial_double_stance": "initial double stance",
                 "single_stance": "single stance",
                 "terminal_double_stance": "terminal double stance",
                 "swing": "swing"}


def _window_lines(metrics: dict, num) -> list[str]:
    """Per window of the cycle: true / felt / estimated at hip and knee,
    and the person's mean |net force| on the exo."""
    win = metrics.get("windows_nm_per_kg")
    if not win:
        return []
    force = metrics.get("person_net_force_n_per_kg") or {}
    out = ["by window [Nm/kg]           hip: true   felt    est   "
           "knee: true   felt    est   net force |x| / |z| [N/kg]"]
    for w, name in _WINDOW_NAMES.items():
        h, k = win["hip"][w], win["knee"][w]
        f = force.get(w) or {}
        fx, fz = f.get("horizontal"), f.get("vertical")
        out.append(f"  {name:22s}   {num(h['true'])} {num(h['felt'])} "
                   f"{num(h['estimated'])}     {num(k['true'])} "
                   f"{num(k['felt'])} {num(k['estimated'])}   "
                   f"{num(fx)} / {num(fz)}")
    return out


def _saturation_detail(metrics: dict) -> str:
    """`` (16 ticks at the limit, 14 in double stance; at 2 of them the
    true interaction needed more)``: at those no command within the limit
    would have removed the true interaction with the motion unchanged
    (``runs.saturation.saturation_counts``; in double stance the best command
    of the closed chain)."""
    sat = metrics.get("saturated_ticks")
    if sat is None:
        return ""
    need = metrics.get("saturated_ticks_needed")
    ds = metrics.get("saturated_ticks_double_stance")
    where = f", {ds} in double stance" if sat and ds is not None else ""
    if not sat or need is None:
        return f" ({sat} ticks at the limit{where})"
    return (f" ({sat} ticks at the limit{where}; at {need} of them the true "
            "interaction needed more)")


def _fault_detail(metrics: dict) -> str:
    """`` (QP_FAILED 6, COMMAND_CLIPPED 8)``: the ticks per fault bit."""
    by_bit = metrics.get("fault_ticks_by_bit")
    return f" ({format_fault_counts(by_bit)})" if metrics.get("faults") \
        and by_bit else ""
