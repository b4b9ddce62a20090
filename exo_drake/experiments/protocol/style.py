"""The one look of every figure: a colour per condition, a style per
quantity, the axis labels with units, the rcParams.

Colours :data:`PALETTE` (Okabe and Ito's colour-blind-safe set; Wong, Nature
Methods 8:441, 2011) for no-drive (c1), simplified (c2), WECC (c3) and
``wecc-closed-chain``; quantities :data:`QUANTITIES`: ``tau_true`` (ground
truth), ``felt``, ``tau_wb`` (the paper's basis, the whole-body estimate)
and ``tau_est`` (the controller's estimate). Draw inside
:func:`figure_style` on a :func:`new_figure`.
"""

from __future__ import annotations

import contextlib
import dataclasses as dc
import re
from pathlib import Path
from typing import Iterator, Sequence

import matplotlib
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.font_manager import FontProperties
from matplotlib.patches import Patch

from exo_drake.logs.paper_values import (CLOSED_CHAIN, CONDITION_LABELS,
                                         CONDITION_NAMES)
from exo_drake.runs.run_folder import atomic_output


CONDITION_ORDER = ("no-drive", "simplified", "wecc", CLOSED_CHAIN)
PALETTE = {
    "no-drive": "#6e6e6e",      # grey: the passive exo
    "simplified": "#0072b2",    # blue
    "wecc": "#d55e00",          # vermillion
    CLOSED_CHAIN: "#cc79a7",    # reddish purple
}
OTHER_COLORS = ("#009e73", "#e69f00", "#56b4e9", "#000000")  # non-conditions
_NAMES = CONDITION_NAMES


@dc.dataclass(frozen=True)
class Quantity:
    """How one quantity is named and drawn."""

    label: str        # what it is, for an axis or a legend
    short: str        # one or two words, for a legend entry
    linestyle: str
    marker: str


QUANTITIES = {
    "tau_true": Quantity("ground-truth τ_int (cuffs, simulation)",
                         "ground truth", "-", "o"),
    "felt": Quantity("felt τ_int (moment of the person's wrenches at the "
                     "joints)", "felt", ":", "^"),
    "tau_wb": Quantity("paper's basis: whole-body estimate of τ_int",
                       "paper's basis (whole-body estimate)", "--", "s"),
    "tau_est": Quantity("controller's own estimate of τ_int",
                        "controller's estimate", "-.", "D"),
}

RC = {
    "figure.dpi": 110,
    "savefig.dpi": 110,
    "font.size": 8.5,
    "axes.titlesize": 9.5,
    "axes.labelsize": 8.5,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "grid.linewidth": 0.6,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "legend.fontsize": 7.5,
    "legend.frameon": False,
    "xtick.labelsize": 7.5,
    "ytick.labelsize": 7.5,
    "lines.linewidth": 1.5,
    "figure.titlesize": 10,
    "axes.prop_cycle": matplotlib.cycler(color=list(OTHER_COLORS)),
}


@contextlib.contextmanager
def figure_style() -> Iterator[None]:
    """The project's rcParams, for the figures drawn inside the block only
    (``matplotlib.rc_context``: a notebook's own style is left alone)."""
    with matplotlib.rc_context(RC):
        yield


def new_figure(nrows: int, ncols: int, size: tuple[float, float], **kw):
    """``(Figure, axes[nrows, ncols])`` on an Agg canvas (the object API:
    no pyplot, no global backend switch, headless); call inside
    :func:`figure_style` so the figure takes the style."""
    fig = Figure(figsize=size)
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=False, **kw)
    return fig, axes


def suptitle_height(fig: Figure) -> float:
    """The figure-height fraction a (multi-line) suptitle of the style's
    ``figure.titlesize`` takes at the top, with a margin; 0 without one."""
    text = fig.get_suptitle()
    if not text:
        return 0.0
    size = FontProperties(size=matplotlib.rcParams["figure.titlesize"]
                          ).get_size_in_points()
    lines = text.count("\n") + 1
    return (lines * 1.35 * size + 8.0) / 72.0 / fig.get_figheight()


def save(fig: Figure, path: str | Path, *, rect=None) -> Path:
    """Lay out and write ``fig`` as PNG to ``path`` (folders made), whole or
    not at all (runs/run_folder.atomic_output: a full disk leaves no
    truncated figure and names the file)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if rect is None:
        rect = (0.0, 0.0, 1.0, 1.0 - suptitle_height(fig))
    # ``rect`` keeps the suptitle's lines (or the caller's own text) free:
    # tight_layout alone lays the panels out under a one-line title only
    fig.tight_layout(rect=rect)
    with atomic_output(path) as tmp:
        fig.savefig(tmp, format="png")
    return path


def color(condition: str) -> str:
    """The condition's colour (a condition not in :data:`PALETTE`: black)."""
    return PALETTE.get(condition, "#000000")


def condition_name(condition: str) -> str:
    """"WECC (c3)", "No-drive (c1)", "WECC closed chain (c4)", ..."""
    name = _NAMES.get(condition, condition)
    label = CONDITION_LABELS.get(condition)
    return f"{name} ({label})" if label else name


def condition_handles(conditions: Sequence[str], *, alpha: float = 0.6
                      ) -> list[Patch]:
    """Legend patches drawn as the box faces of :func:`color` (the same
    alpha, a black edge), one per condition."""
    return [Patch(facecolor=color(c), edgecolor="k", alpha=alpha,
                  label=condition_name(c)) for c in conditions]


def torque_label(quantity: str, *, per_kg: bool = True,
                 measure: str | None = None) -> str:
    """An interaction-torque axis label naming the quantity and its unit,
    e.g. "paper's basis: whole-body estimate of τ_int [Nm/kg]";
    ``measure`` (e.g. "mean |.| per cycle") is prefixed."""
    unit = "Nm/kg" if per_kg else "Nm"
    q = QUANTITIES[quantity].label
    return f"{measure} of {q} [{unit}]" if measure else f"{q} [{unit}]"


GAIT_CYCLE_LABEL = "gait cycle [%] (heel strike to heel strike)"

# Units of the fields a sweep varies (scenario fields and exo parameters),
# by pattern on the dotted name; the scenario's dataclasses and
# models/x2_params.yaml state them (exo_drake/config/).
_FIELD_UNITS = (
    (r"(^|\.)torsional_stiffness$", "N m/rad"),
    (r"(^|\.)torsional_damping$", "N m s/rad"),
    (r"^cuffs\.\w+\.stiffness$", "N/m"),
    (r"^cuffs\.\w+\.damping$", "N s/m"),
    (r"^cuffs\.(thigh|shank)\.position$", "fraction of the segment"),
    (r"^cuffs\.(trunk_brace|foot_strap)\.position$", "m"),
    (r"^person\.joint_stiffness$", "N m/(rad kg)"),
    (r"^person\.joint_damping$", "N m s/(rad kg)"),
    (r"^person\.rail_stiffness$", "N/m"),
    (r"^person\.rail_damping$", "N s/m"),
    (r"^person\.trunk_stiffness$", "N m/rad"),
    (r"^person\.trunk_damping$", "N m s/rad"),
    (r"^person\.(rail_weight_support|learning_gain)$", "–"),
    (r"^person\.relax_strides$", "strides"),
    (r"^sensors\.torque_noise_std$", "Nm"),
    (r"^sensors\.imu_pitch_(noise_std|bias)$", "rad"),
    (r"^sensors\.imu_rate_(noise_std|bias)$", "rad/s"),
    (r"^sensors\.grf_noise_std$", "N"),
    (r"^contact\.(sole_)?friction$", "–"),
    (r"^contact\.(sole_)?stiffness$", "N/m"),
    (r"^contact\.(sole_)?relaxation_time$", "s"),
    (r"(^|\.)time_step$", "s"),
    (r"^duration$", "s"),
    (r"^subject\.body_mass$", "kg"),
    (r"^subject\.(height|thigh_length|shank_length)$", "m"),
    (r"^params\.virtual_mass_(single|double)\.\w+$", "kg"),
    (r"^params\.limits\.torque_max$", "Nm"),
    (r"^params\.limits\.power_max$", "W"),
    (r"^params\.limits\.velocity_max$", "rad/s"),
    (r"^params\.drive\.coulomb$", "Nm"),
    (r"^params\.drive\.viscous$", "Nm s/rad"),
    (r"^params\.drive\.rotor_inertia$", "kg m²"),
    (r"^params\.control_period$", "s"),
    (r"(^|\.)\w*(length|height|radius)$", "m"),
    (r"(^|\.)\w*mass$", "kg"),
)


def field_unit(field: str) -> str | None:
    """The unit of a swept field (``cuffs.thigh.stiffness`` -> "N/m"),
    ``None`` if the project does not know it. Linked fields ``A+B`` take
    the unit of ``A`` when every field has the same."""
    parts = field.split("+")
    if len(parts) > 1:
        units = {field_unit(p) for p in parts}
        return units.pop() if len(units) == 1 else None
    for pattern, unit in _FIELD_UNITS:
        if unit is not None and re.search(pattern, field):
            return unit
    return None


def field_label(field: str) -> str:
    """An x-axis label for a swept field: its name and unit in brackets
    (``[–]`` for a ratio, ``[unit?]`` when the unit is not known)."""
    unit = field_unit(field)
    return f"{field} [{unit if unit is not None else 'unit?'}]"
