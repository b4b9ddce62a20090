"""Markdown tables of the experiment report (Tables III, VI, VII, VIII-shaped,
with the paper's values alongside) from the results dict of
:func:`exo_drake.experiments.protocol.report.build_results`."""

from __future__ import annotations

import math
from typing import Mapping, Sequence

from exo_drake.logs import paper_values as pv

CONDITIONS = tuple(pv.CONDITION_LABELS)   # no-drive, simplified, wecc, closed chain


def _f(x, nd: int = 3) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    return f"{x:.{nd}f}"


def _p(p) -> str:
    if p is None or not math.isfinite(p):
        return "–"
    return "<0.001" if p < 0.001 else f"{p:.3f}"


def _ms(mean, sd, nd=3) -> str:
    return f"{_f(mean, nd)} ({_f(sd, nd)})"


def _paper_num(x: float) -> str:
    return f"{x:.3f}" if 0 < abs(x) < 0.01 else f"{x:.2f}"


def _paper_ms(t) -> str:
    return f"{_paper_num(t[0])} ({_paper_num(t[1])})"


def pairwise_p(block: Mapping) -> dict:
    """``{row key: {(a, b): p}}`` from a results block: Tukey's adjusted p
    for each pair, or, with exactly two conditions and no post-hoc, the
    ANOVA p of the condition effect (as Fig. 8 marks it)."""
    out = {}
    for key, r in block.items():
        if r.get("tukey"):
            out[key] = {(t["a"], t["b"]): t["p_adj"] for t in r["tukey"]
                        if t["p_adj"] is not None}
        else:
            present = [c for c, n in r["n"].items() if n > 0]
            if len(present) == 2 and r["p_condition"] is not None:
                out[key] = {(present[0], present[1]): r["p_condition"]}
    return out


def _row_label(key: str) -> str:
    j, ph = key.split("/")
    return f"{j.capitalize()}/{'WC' if ph == 'whole' else ph.capitalize()}"


def table_vi_markdown(block: Mapping, conds: Sequence[str]) -> str:
    """Table VI-shaped: mean (SD), p, Tukey's HSD; paper values alongside."""
    head = ["Joint/Phase"]
    for c in conds:
        head += [f"{pv.CONDITION_NAMES[c]} ({pv.CONDITION_LABELS[c]})", "paper"]
    head += ["p", "paper p", "Tukey's HSD", "paper HSD"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for key, r in block.items():
        j, ph = key.split("/")
        paper = pv.TABLE_VI.get((j, ph), {})
        row = [_row_label(key)]
        for c in conds:
            row += [_ms(r["mean"][c], r["sd"][c]),
                    _paper_ms(paper[c]) if c in paper else "–"]
        row += [_p(r["p_condition"]), paper.get("p", "–"), r["ordering"] or "–",
                paper.get("hsd", "–")]
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def table_viii_markdown(block: Mapping, conds: Sequence[str]) -> str:
    """Table VIII-shaped: mean (SD) and the ANOVA p; paper alongside."""
    head = ["Joint/Phase"]
    for c in conds:
        head += [f"{pv.CONDITION_NAMES[c]} ({pv.CONDITION_LABELS[c]})", "paper"]
    head += ["p", "paper p"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for key, r in block.items():
        j, ph = key.split("/")
        paper = pv.TABLE_VIII.get((j, ph), {})
        row = [_row_label(key)]
        for c in conds:
            row += [_ms(r["mean"][c], r["sd"][c]),
                    _paper_ms(paper[c]) if c in paper else "–"]
        row += [_p(r["p_condition"]), paper.get("p", "–")]
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def plain_table(block: Mapping, conds: Sequence[str], hsd: bool) -> str:
    head = ["Joint/Phase"] + [f"{pv.CONDITION_NAMES[c]} ({pv.CONDITION_LABELS[c]})"
                              for c in conds] + ["p"] + (["Tukey's HSD"] if hsd else [])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for key, r in block.items():
        row = [_row_label(key)] + [_ms(r["mean"][c], r["sd"][c]) for c in conds]
        row += [_p(r["p_condition"])] + ([r["ordering"] or "–"] if hsd else [])
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def table_vii_markdown(effort: Mapping) -> str:
    """Table VII-shaped (joints of the person instead of muscles)."""
    if not effort or not effort.get("joints"):
        return "_No human-effort data._"
    any_j = next(iter(effort["joints"].values()))
    conds = [c for c in CONDITIONS if c in any_j["mean"]]
    head = ["Person's joint"] + [f"{pv.CONDITION_NAMES[c]} ({pv.CONDITION_LABELS[c]})"
                                 for c in conds] + ["p", "Tukey's HSD"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for j, r in effort["joints"].items():
        row = [j] + [_ms(r["mean"][c], r["sd"][c], 2) for c in conds]
        row += [_p(r["p_condition"]), r["ordering"] or "–"]
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def table_iii_markdown(fr: Mapping) -> str:
    """Table III-shaped: identified vs simulated truth vs paper."""
    head = ["Joint", "c0 [Nm]", "c0 true", "c0 paper", "c1 [Nm s]", "c1 true",
            "c1 paper", "R²", "paper R²", "samples"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    order = ("left_hip", "right_hip", "left_knee", "right_knee")  # as printed
    for name in order:
        if name not in fr["joints"]:
            continue
        f = fr["joints"][name]
        p = pv.TABLE_III[name]
        lines.append("| " + " | ".join([
            name.replace("_", " ").capitalize(), _f(f["c0"], 2),
            _f(f.get("c0_true"), 2), f"{p['c0']:.2f}", _f(f["c1"], 2),
            _f(f.get("c1_true"), 2), f"{p['c1']:.2f}", _f(f["r2"], 3),
            f"{p['r2']:.2f}", str(f["n_samples"])]) + " |")
    return "\n".join(lines)


def step_line(st: Mapping, exp: str) -> str:
    parts = []
    for c, v in st.items():
        paper = pv.STEP_TIMES.get(exp, {}).get(c)
        parts.append(f"{pv.CONDITION_NAMES[c]}: {_f(v['mean'], 2)} ± {_f(v['sd'], 2)} s"
                     + (f" (paper {paper[0]:.2f} ± {paper[1]:.2f})" if paper else ""))
    return "Step times: " + "; ".join(parts) + "."


def notes_markdown(block: Mapping) -> str:
    """Why rows of a results block have no test (one line per distinct
    reason, naming the rows), or ``""``."""
    by_note: dict[str, list[str]] = {}
    for key, r in block.items():
        note = r.get("test_note")
        if note:
            label = _row_label(key) if "/" in key else key
            by_note.setdefault(note, []).append(label)
    return "\n".join(f"_{', '.join(rows)}: {note}._"
                     for note, rows in by_note.items())


def floor_markdown(r: Mapping, conds: Sequence[str]) -> list[str]:
    """The control-law floor m_virt |q̈| and the ratios to it."""
    if "control_law_floor_nm_per_kg" not in r:
        return []
    head = ["Joint/Phase"] + [f"{pv.CONDITION_NAMES[c]} floor" for c in conds] \
        + [f"{pv.CONDITION_NAMES[c]} true / est. ratio" for c in conds]
    rows = ["| " + " | ".join(head) + " |",
            "|" + "---|" * len(head)]
    for key, blk in r["control_law_floor_nm_per_kg"].items():
        row = [_row_label(key)] + [_f(blk["mean"][c]) for c in conds]
        for c in conds:
            fr = r["floor_ratio"][c][key]
            row.append(f"{_f(fr['true'], 2)} / {_f(fr['estimated'], 2)}")
        rows.append("| " + " | ".join(row) + " |")
    return ["Control-law floor m_virt |q̈| (eq. 21 with perfect estimation and "
            "tracking; Table IV masses by gait state, the exo's measured q̈ "
            "low-passed at 10 Hz), Nm/kg, and |τ_int − τ_int*| over it (ground "
            "truth / the controller's estimate):", "", *rows, ""]


def inertia_markdown(r: Mapping, conds: Sequence[str]) -> list[str]:
    """The whole-body estimate's error without and with M_i q̈."""
    if "estimator_error_inertia_nm_per_kg" not in r:
        return []
    blk = r["estimator_error_inertia_nm_per_kg"]
    head = ["Joint/Phase"] + [f"{pv.CONDITION_NAMES[c]} eq. 15 / + M q̈"
                              for c in conds]
    rows = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for key in blk["none"]:
        rows.append("| " + " | ".join(
            [_row_label(key)] + [f"{_f(blk['none'][key]['mean'][c])} / "
                                 f"{_f(blk['measured'][key]['mean'][c])}"
                                 for c in conds]) + " |")
    return ["Whole-body estimate's error |estimate − truth| without (eq. 15, "
            "the paper's) and with the inertial term M_i q̈ from the measured "
            "rates (10 Hz zero-phase, offline; Section VI), Nm/kg:", "",
            *rows, ""]


_WINDOW_LABELS = {"initial_double_stance": "initial double stance",
                  "single_stance": "single stance",
                  "terminal_double_stance": "terminal double stance",
                  "swing": "swing"}


def window_markdown(r: Mapping, conds: Sequence[str]) -> list[str]:
    """The by-window table of a results block (``r["windows"]``, report.
    result_blocks.window_results): per window and joint, true / felt / whole-body
    estimate of each condition, then the person's net force on the exo.
    Empty without the block."""
    w = r.get("windows")
    if not w:
        return []
    it, nf = w["interaction_torque_nm_per_kg"], w["person_net_force_n_per_kg"]
    head = ["Window", "Joint"] + [
        f"{pv.CONDITION_NAMES[c]} ({pv.CONDITION_LABELS[c]})" for c in conds]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for key, label in _WINDOW_LABELS.items():
        for j in ("hip", "knee"):
            cells = [label, j]
            for c in conds:
                x = it[c][j][key]
                cells.append(f"{_f(x['true'])} / {_f(x['felt'])} / "
                             f"{_f(x['paper_basis'])}")
            lines.append("| " + " | ".join(cells) + " |")
        cells = [label, "net force"]
        for c in conds:
            f = nf[c][key]
            cells.append(f"{_f(f['horizontal'])} / {_f(f['vertical'])}")
        lines.append("| " + " | ".join(cells) + " |")
    return ["By window of the gait cycle (initial double stance: own heel "
            "strike until the other foot is off; terminal double stance: "
            "the other foot down until own toe-off), mean over every cycle "
            "of both legs and all subjects: true / felt / whole-body "
            "estimate [Nm/kg]; net force: the person's mean |horizontal| / "
            "|vertical| net force on the exo [N/kg]:", "",
            "\n".join(lines), ""]
