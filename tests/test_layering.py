"""The package floors of docs/architecture.md ("Layers"): every package is a
floor and a module imports only from its own floor or below (imports inside
functions and ``importlib`` loads included); inside ``control/``,
``experiments/`` and ``cli/`` the subpackages are floors too. The
controller side (``control/``) and the plant side (``station/``) never
import each other; the oracles of ``reference/`` are for the tests (and the
bench that times one against the kernel); no two modules import each other
in a cycle; no subcommand imports another. Parsed from the sources with
``ast``; nothing is imported."""

import ast
from pathlib import Path

import pytest

from exo_drake.dynamics.aot import kernel_modules

PKG = Path(__file__).resolve().parents[1] / "exo_drake"

# (floor, floor inside the package) of each package or module, by the
# longest dotted prefix below exo_drake (docs/architecture.md, "Layers")
FLOORS = {
    "ports": (1, 0), "config": (1, 0),
    "dynamics": (2, 0), "logs": (2, 0),
    "station": (3, 0),
    "control": (3, 0), "control.blocks": (3, 1), "control.fused": (3, 2),
    "control.reestimate": (3, 2), "control.diagrams": (3, 3),
    "control.factory": (3, 4),
    "hardware": (4, 0), "reference": (4, 0),
    "runs": (5, 0),
    "experiments": (6, 0), "experiments.friction": (6, 1),
    "experiments.protocol": (6, 2), "experiments.batch": (6, 3),
    "cli.flags": (7, 1), "cli.arguments": (7, 2), "cli.resolve": (7, 2),
    "cli": (7, 3), "cli.main": (7, 4),
    "api": (7, 0), "__init__": (7, 0),
}
ROOT_MODULES = {"__init__", "api", "ports"}
NEVER = {"control": {"station"}, "station": {"control", "hardware"}}
# who may import the reference oracles besides the tests
REFERENCE_USERS = {"exo_drake.runs.bench"}


def _modules() -> dict[str, Path]:
    out = {}
    for p in PKG.rglob("*.py"):
        if "lcmtypes" in p.parts:
            continue
        rel = p.relative_to(PKG.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__" and len(parts) > 2:
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


def _command_table(tree: ast.Module) -> list[str]:
    """The modules of the CLI's command table (``SUBCOMMANDS``, name ->
    module of ``cli/``), which ``cli/main.py`` loads by ``importlib``."""
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(
                isinstance(t, ast.Name) and t.id == "SUBCOMMANDS"
                for t in node.targets):
            return [f"exo_drake.cli.{m}"
                    for m in ast.literal_eval(node.value).values()]
    raise AssertionError("cli/main.py has no SUBCOMMANDS table")


def _dynamic(name: str, tree: ast.Module) -> list[str] | None:
    """The modules an ``importlib.import_module`` / ``__import__`` call of
    ``name`` can load (None: one the test cannot follow)."""
    found: list[str] = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call):
            continue
        f = node.func
        fname = (f.attr if isinstance(f, ast.Attribute)
                 else f.id if isinstance(f, ast.Name) else "")
        if fname not in ("import_module", "__import__") or not node.args:
            continue
        arg = node.args[0]
        if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
            found.append(arg.value)
        elif name == "exo_drake.cli.main":
            found += _command_table(tree)
        elif name == "exo_drake.runs.aot_compile":   # the kernels' modules
            found += kernel_modules()
        else:
            return None
    return found


def _imports(name: str, path: Path, known: set[str]) -> set[str]:
    found = set()
    pkg = name.rsplit(".", 1)[0] if path.name != "__init__.py" else name
    tree = ast.parse(path.read_text())
    dynamic = _dynamic(name, tree)
    assert dynamic is not None, f"{name}: an importlib load the test cannot follow"
    targets_all = list(dynamic)
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets_all += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")[:len(pkg.split(".")) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            targets_all += [f"{mod}.{a.name}" for a in node.names] + [mod]
    for t in targets_all:
        while t and t not in known and "." in t:
            t = t.rsplit(".", 1)[0]
        if t in known and t != name:
            found.add(t)
    return found


MODULES = _modules()
GRAPH = {m: _imports(m, p, set(MODULES)) for m, p in MODULES.items()}


def _rel(m: str) -> str:
    return m.split(".", 1)[1] if "." in m else "__init__"


def _top(m: str) -> str:
    return _rel(m).split(".")[0]


def _floor(m: str) -> tuple[int, int]:
    parts = _rel(m).split(".")
    for n in range(len(parts), 0, -1):
        key = ".".join(parts[:n])
        if key in FLOORS:
            return FLOORS[key]
    raise KeyError(m)


def test_every_module_has_a_floor():
    missing = []
    for m in MODULES:
        try:
            _floor(m)
        except KeyError:
            missing.append(m)
    assert missing == []


def test_the_package_root_holds_only_init_api_and_ports():
    loose = sorted(p.stem for p in PKG.glob("*.py"))
    assert set(loose) <= ROOT_MODULES, loose


@pytest.mark.parametrize("module", sorted(MODULES))
def test_imports_point_down(module):
    me = _floor(module)

    def up(t):
        there = _floor(t)
        if there[0] != me[0]:
            return there[0] > me[0]
        # the same floor: inside one package its subpackages are floors
        return _top(t) == _top(module) and there[1] > me[1]

    ups = sorted(t for t in GRAPH[module] if up(t))
    assert not ups, f"{module} (floor {me}) imports {ups}"
    banned = sorted(t for t in GRAPH[module]
                    if _top(t) in NEVER.get(_top(module), ()))
    assert not banned, f"{module} imports {banned}"
    if module not in REFERENCE_USERS and _top(module) != "reference":
        oracle = sorted(t for t in GRAPH[module] if _top(t) == "reference")
        assert not oracle, f"{module} imports the test oracles {oracle}"


def test_the_command_table_is_seen():
    """cli/main.py loads each command by importlib; the graph holds those
    edges (a command importing cli.main would be a cycle)."""
    commands = {m for m in GRAPH["exo_drake.cli.main"]
                if _floor(m) == FLOORS["cli"]}
    assert {"exo_drake.cli.simulate", "exo_drake.cli.sweep",
            "exo_drake.cli.sim_hardware"} <= commands
    assert "exo_drake.api" in GRAPH["exo_drake.__init__"]   # its lazy load


def test_commands_never_import_each_other():
    """A subcommand's code calls the library; only the shared flag groups
    and the scenario resolution (``cli.flags``, ``cli.resolve``) are common
    to them."""
    for m in MODULES:
        if m.startswith("exo_drake.cli.") and _floor(m) == FLOORS["cli"]:
            other = sorted(t for t in GRAPH[m] if t.startswith("exo_drake.cli.")
                           and _floor(t) == FLOORS["cli"])
            assert not other, f"{m} imports {other}"


def test_no_import_cycles():
    """Depth-first search for a back edge among the modules."""
    state, stack = {}, []

    def visit(m):
        state[m] = "open"
        stack.append(m)
        for t in sorted(GRAPH[m]):
            if state.get(t) == "open":
                cycle = stack[stack.index(t):] + [t]
                pytest.fail("import cycle: " + " -> ".join(cycle))
            if t not in state:
                visit(t)
        stack.pop()
        state[m] = "done"

    for m in sorted(MODULES):
        if m not in state:
            visit(m)


def test_no_module_is_over_500_lines():
    """One concern a file: no module of the package (the generated LCM
    types aside) over 500 lines."""
    long = {m: n for m, p in MODULES.items()
            if (n := len(p.read_text().splitlines())) > 500}
    assert long == {}
