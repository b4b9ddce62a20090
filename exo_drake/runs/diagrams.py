"""The Graphviz graphs of the system Diagrams (``exo-drake diagrams``).

For every :data:`REGISTRY` entry (name -> builder of a Drake ``Diagram``):
``<out>/<name>.dot`` (the top level, :func:`overview_graphviz`),
``<name>.ports.dot`` (every port) and ``<name>/<subsystem>.dot``, with an
``.svg`` of each when ``dot`` is on the PATH. The files are deterministic
(:func:`canonical_graphviz` renumbers Drake's system ids and sorts edges).
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path
from typing import Callable, Dict

from exo_drake.control.factory import ControllerConfig, make_controller
from exo_drake.hardware.interface import make_hardware_diagram
from exo_drake.hardware.sim_robot import make_sim_robot_diagram
from exo_drake.runs.simulation import build_simulation
from exo_drake.config.scenario import load_scenario



def _controller(params, **config):
    return make_controller(ControllerConfig(**config), params)


def _wecc(params):
    """WECC as it runs (the default ControllerConfig: the fused tick)."""
    return _controller(params)


def _wecc_reference(params):
    """The multi-system WECC Diagram: the reference structure."""
    return _controller(params, form="diagram")


def _simplified(params):
    """The simplified controller as it runs (the fused tick)."""
    return _controller(params, kind="simplified")


def _simplified_reference(params):
    """The multi-system simplified Diagram: the reference structure."""
    return _controller(params, kind="simplified", form="diagram")


def _hardware(params):
    """The running WECC controller behind the LCM interface (`exo-drake
    hardware`; the LCM-driven loop fixes ``lcm_status`` and publishes
    ``lcm_command``)."""
    return make_hardware_diagram(params, controller=_controller(params))


def _sim_robot(params):
    """The simulated exo over LCM (`exo-drake sim-hardware`; the robot loop
    publishes ``lcm_status`` and fixes ``lcm_command``), default
    scenario."""
    return make_sim_robot_diagram(load_scenario(), params).diagram


def _simulation(params):
    """The directly wired simulation (`exo-drake simulate`): station +
    WECC controller + loggers, default scenario."""
    return build_simulation(load_scenario(), params).diagram


REGISTRY: Dict[str, Callable] = {
    "wecc_controller": _wecc,
    "wecc_controller_reference": _wecc_reference,
    "simplified_controller": _simplified,
    "simplified_controller_reference": _simplified_reference,
    "hardware": _hardware,
    "sim_robot": _sim_robot,
    "simulation": _simulation,
}


def register(name: str, builder: Callable) -> None:
    """Add ``builder(params) -> Diagram`` under ``name`` (file stem)."""
    if not name or "/" in name:
        raise ValueError(f"name: must be a non-empty file stem, got {name!r}")
    REGISTRY[name] = builder


# Node and cluster names that carry a system id or an address.
_ID = re.compile(r"(?<![0-9A-Za-z])(clusters|cluster|drakelcminterface|s|_)"
                 r"(\d+)")


def canonical_graphviz(text: str) -> str:
    """``GetGraphvizString`` output made independent of the process: the
    ids in node and cluster names renumbered in order of first appearance,
    and each run of consecutive edge lines sorted."""
    ids: dict[str, str] = {}

    def rename(m: re.Match) -> str:
        return m.group(1) + ids.setdefault(m.group(2), str(len(ids)))

    lines = _ID.sub(rename, text).split("\n")
    out, run = [], []
    for line in lines:
        if " -> " in line and line.count("[") <= 1:
            run.append(line)
            continue
        out.extend(sorted(run))
        run = []
        out.append(line)
    out.extend(sorted(run))
    return "\n".join(out)


def _label(system) -> str:
    name = system.get_name()
    return type(system).__name__ if _unnamed(system) else name


def _unnamed(system) -> bool:
    return "@" in system.get_name()  # Drake's default name: class@address


def _html(text: str) -> str:
    return (text.replace("&", "&amp;").replace("<", "&lt;")
            .replace(">", "&gt;"))


def overview_graphviz(diagram) -> str:
    """The top level of ``diagram`` on one screen: one box per subsystem
    (its name and class, no port list), one edge per pair of connected
    boxes labelled with the signals it carries (``output -> input`` where
    the names differ), the Diagram's own inputs and outputs as two boxes.
    Unnamed subsystems of one class without outputs (the loggers) are one
    box ``Class xN``. Built from ``Diagram.connection_map()``; the ports of
    each subsystem are in its own graph (:func:`export`)."""
    systems = list(diagram.GetSystems())
    node: dict[int, str] = {}
    boxes: dict[str, str] = {}
    merged: dict[str, int] = {}
    for i, s in enumerate(systems):
        if _unnamed(s) and s.num_output_ports() == 0:
            key = f"many_{type(s).__name__}"
            merged[key] = merged.get(key, 0) + 1
            node[id(s)] = key
            continue
        node[id(s)] = f"n{i}"
        title = (f"<B>{_html(_label(s))}</B>" if _unnamed(s) else
                 f"<B>{_html(s.get_name())}</B><BR/>"
                 f"<FONT POINT-SIZE=\"10\">{type(s).__name__}</FONT>")
        boxes[f"n{i}"] = title
    for key, n in merged.items():
        boxes[key] = f"<B>{key[5:]}</B> x{n}"
    edges: dict[tuple[str, str], list[str]] = {}

    def signal(out_name: str, in_name: str) -> str:
        return out_name if out_name == in_name else f"{out_name} -> {in_name}"

    for (dst, i_in), (src, i_out) in diagram.connection_map().items():
        edges.setdefault((node[id(src)], node[id(dst)]), []).append(signal(
            src.get_output_port(i_out).get_name(),
            dst.get_input_port(i_in).get_name()))
    for k in range(diagram.num_input_ports()):
        port = diagram.get_input_port(k)
        for dst, i_in in diagram.GetInputPortLocators(port.get_index()):
            edges.setdefault(("inputs", node[id(dst)]), []).append(signal(
                port.get_name(), dst.get_input_port(i_in).get_name()))
    for k in range(diagram.num_output_ports()):
        port = diagram.get_output_port(k)
        src, i_out = diagram.get_output_port_locator(port.get_index())
        edges.setdefault((node[id(src)], "outputs"), []).append(signal(
            src.get_output_port(i_out).get_name(), port.get_name()))
    lines = ["digraph overview {", "rankdir=TB", "node [shape=box, "
             "style=rounded, fontname=Helvetica]", "edge [fontname=Helvetica,"
             " fontsize=9]",
             f"labelloc=t; label=<<B>{_html(diagram.get_name())}</B> "
             f"({len(systems)} subsystems; ports: one graph per subsystem)>"]
    if diagram.num_input_ports():
        lines.append("inputs [shape=cds, style=filled, fillcolor=lightblue,"
                     " label=\"inputs\"]")
    if diagram.num_output_ports():
        lines.append("outputs [shape=cds, style=filled, fillcolor="
                     "palegreen, label=\"outputs\"]")
    lines += [f"{k} [label=<{v}>]" for k, v in boxes.items()]
    for (a, b), names in sorted(edges.items()):
        label = "\\l".join(_html(n) for n in sorted(set(names))) + "\\l"
        lines.append(f'{a} -> {b} [label="{label}"]')
    lines.append("}")
    return "\n".join(lines) + "\n"


def _render(dot_path: Path, svg: bool) -> list[Path]:
    dot = shutil.which("dot")
    if not (svg and dot):
        return []
    svg_path = dot_path.with_suffix(".svg")
    subprocess.run([dot, "-Tsvg", str(dot_path), "-o", str(svg_path)],
                   check=True, timeout=120)
    return [svg_path]


def export(name: str, diagram, out: Path, *, max_depth: int = 1,
           svg: bool = True) -> list[Path]:
    """Write, with .svg beside each .dot if asked and ``dot`` exists:
    ``name``.dot, the top level (:func:`overview_graphviz`);
    ``name``.ports.dot, Drake's ``GetGraphvizString(max_depth)`` of the
    whole Diagram (every port; wide); and ``name``/<subsystem>.dot, Drake's
    graph of each named subsystem (``GetSubsystemByName``, depth 1)."""
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for path, text in (
            (out / f"{name}.dot", overview_graphviz(diagram)),
            (out / f"{name}.ports.dot", canonical_graphviz(
                diagram.GetGraphvizString(max_depth=max_depth)))):
        path.write_text(text)
        written += [path, *_render(path, svg)]
    sub_dir = out / name
    if sub_dir.is_dir():  # subsystems renamed or removed since: no stale file
        for old in sub_dir.glob("*.*"):
            if old.suffix in (".dot", ".svg"):
                old.unlink()
    for s in diagram.GetSystems():
        if _unnamed(s):
            continue
        sub_dir.mkdir(exist_ok=True)
        path = sub_dir / f"{s.get_name()}.dot"
        sub = diagram.GetSubsystemByName(s.get_name())
        path.write_text(canonical_graphviz(sub.GetGraphvizString(max_depth=1)))
        written += [path, *_render(path, svg)]
    return written
