"""The doors between the project's packages, checked on the source and on real imports.

Three rules (README, "Architecture"; docs/architecture.md):

1. The mathematics (``odrc.model``, ``odrc.waves``, ``odrc.wave_kinematics``, ``odrc.current``,
   ``odrc.design``, ``odrc.approx``, ``odrc.compensation``, ``odrc.optimal``) and the
   controllers (``odrc.controllers``) never import MuJoCo, pymavlink, the plant
   (``odrc.plant``) or the bridge (``hil``).  Checked twice: in a fresh interpreter through
   ``sys.modules`` after a real import, and on the source, where a lazy import inside a
   function counts too.
2. No import cycle between modules of ``odrc`` and ``hil``.
3. ``hil`` depends on ``odrc`` through public names only, and ``odrc`` reaches ``hil`` only
   where the command line is put together.

The import graph is read from the source with :mod:`ast`.  An edge A -> B means that module A
has an ``import`` or ``from ... import`` statement naming module B, anywhere in the file:
at the top, inside a function (a lazy import is still a dependency: the code cannot run
without B, and a cycle through a lazy import is still a cycle a change can close), or inside
``try``.  Only statements under ``if TYPE_CHECKING:`` are left out: they never run.  Relative
imports are resolved against the importing module's package.  ``from P import n`` is an edge
to ``P.n`` when that is a module of the project, else to ``P``.  Importing ``p.q.r`` runs
``p/__init__.py`` and ``p/q/__init__.py`` first, so it is also an edge to those packages,
except to the importer's own enclosing packages (already being run when it runs).  Imports whose
module name is computed at run time (``importlib.import_module(f"...")``) are invisible to
this reading; ``importlib.import_module("literal")`` is read.
"""

from __future__ import annotations

import ast
import json
import pathlib
import subprocess
import sys
from dataclasses import dataclass, field

import numpy as np
import pytest
import scipy.sparse
from scipy.sparse.csgraph import connected_components

ROOT = pathlib.Path(__file__).resolve().parents[1]
PACKAGES = ("odrc", "hil")

MATHEMATICS = ("odrc.model", "odrc.waves", "odrc.current", "odrc.design", "odrc.approx", "odrc.optimal",
               "odrc.compensation", "odrc.wave_kinematics", "odrc.hull_geometry", "odrc.strip_theory",
               "odrc.six_dof")
PURE = MATHEMATICS + ("odrc.controllers",)
FORBIDDEN_EXTERNAL = ("mujoco", "pymavlink")
FORBIDDEN_INTERNAL = ("odrc.plant", "hil")

# Where the command line is put together: the only odrc module allowed to import hil (it adds
# the `odrc hil` and `odrc autopilot` commands, and hands `odrc run` the pilots in another
# process, mavlink, px4 and ardupilot, as odrc.cli_common.PeerPilot).
ODRC_MODULES_THAT_MAY_IMPORT_HIL = ("odrc.cli",)


# --------------------------------------------------------------------------------------------
# The import graph, read from the source
# --------------------------------------------------------------------------------------------


@dataclass
class Module:
    name: str
    path: pathlib.Path
    is_package: bool
    imports: set[str] = field(default_factory=set)       # project modules it names
    external: set[str] = field(default_factory=set)      # top-level names of other packages
    tree: ast.Module | None = None


def _module_name(path: pathlib.Path) -> tuple[str, bool]:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        return ".".join(parts[:-1]), True
    return ".".join(parts), False


def _discover() -> dict[str, Module]:
    mods = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            name, is_pkg = _module_name(path)
            mods[name] = Module(name, path, is_pkg, tree=ast.parse(path.read_text(), str(path)))
    return mods


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _import_nodes(tree: ast.AST):
    """Every import statement (and literal importlib.import_module call) that can run."""
    stack = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            stack.extend(node.orelse)
            continue
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
              and node.func.attr == "import_module" and node.args
              and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)):
            yield node
        stack.extend(ast.iter_child_nodes(node))


def _resolve_relative(mod: Module, level: int, target: str | None) -> str:
    package = mod.name if mod.is_package else mod.name.rpartition(".")[0]
    parts = package.split(".")
    if level > 1:
        parts = parts[: len(parts) - (level - 1)]
    base = ".".join(parts)
    return f"{base}.{target}" if target else base


def _deepest_project_module(name: str, mods: dict[str, Module]) -> str | None:
    parts = name.split(".")
    for i in range(len(parts), 0, -1):
        cand = ".".join(parts[:i])
        if cand in mods:
            return cand
    return None


def _targets(mod: Module, node, mods: dict[str, Module]):
    """(project modules, external top-level names) that one import statement names."""
    internal, external = set(), set()

    parts = mod.name.split(".")
    ancestors = {".".join(parts[:i]) for i in range(1, len(parts) + 1)}

    def add(name: str) -> None:
        if name.split(".")[0] in PACKAGES:
            hit = _deepest_project_module(name, mods)
            if hit is not None:
                internal.add(hit)
                # Importing p.q.r runs p/__init__ and p/q/__init__ first, unless the importer
                # lives inside them (then they are already being run).
                hp = hit.split(".")
                internal.update(pkg for pkg in (".".join(hp[:i]) for i in range(1, len(hp)))
                                if pkg in mods and pkg not in ancestors)
        else:
            external.add(name.split(".")[0])

    if isinstance(node, ast.Import):
        for alias in node.names:
            add(alias.name)
    elif isinstance(node, ast.ImportFrom):
        base = _resolve_relative(mod, node.level, node.module) if node.level else node.module
        for alias in node.names:
            sub = f"{base}.{alias.name}"
            add(sub if sub in mods else base)
    else:  # importlib.import_module("name"[, package])
        name = node.args[0].value
        if name.startswith("."):
            level = len(name) - len(name.lstrip("."))
            name = _resolve_relative(mod, level, name.lstrip(".") or None)
        add(name)
    return internal, external


def import_graph() -> dict[str, Module]:
    mods = _discover()
    for mod in mods.values():
        for node in _import_nodes(mod.tree):
            internal, external = _targets(mod, node, mods)
            mod.imports |= internal - {mod.name}
            mod.external |= external
    return mods


@pytest.fixture(scope="module")
def graph() -> dict[str, Module]:
    return import_graph()


def _within(name: str, prefix: str) -> bool:
    return name == prefix or name.startswith(prefix + ".")


# --------------------------------------------------------------------------------------------
# 0. The reading of the source itself
# --------------------------------------------------------------------------------------------


def test_the_graph_reader_sees_known_edges(graph):
    """A reader that saw nothing would pass every test below: check it on edges that exist."""
    assert {"odrc", "odrc.model", "odrc.plant", "odrc.controllers", "hil", "hil.bridge"} <= set(graph)
    assert "odrc.cli" in graph["hil.cli"].imports or any(
        _within(m, "odrc") for m in graph["hil.cli"].imports), graph["hil.cli"].imports
    assert "mujoco" in set().union(*(m.external for n, m in graph.items() if _within(n, "odrc.plant")))
    assert "pymavlink" in set().union(*(m.external for n, m in graph.items() if _within(n, "hil")))
    # odrc/cli.py imports hil lazily, inside a function: it must be seen.
    assert any(_within(m, "hil") for m in graph["odrc.cli"].imports), graph["odrc.cli"].imports


def test_relative_imports_resolve(tmp_path):
    mods = {n: Module(n, pathlib.Path(n), p) for n, p in
            [("odrc", True), ("odrc.plant", True), ("odrc.plant.hydro", False), ("odrc.model", False),
             ("odrc.plant.config", False)]}
    src = ("from ..model import f\nfrom . import config\nfrom .config import X\nimport odrc.plant.hydro\n"
           "def g():\n    import mujoco.viewer\n    from odrc import model\n")
    internal, external = set(), set()
    for node in _import_nodes(ast.parse(src)):
        i, e = _targets(mods["odrc.plant.hydro"], node, mods)
        internal |= i
        external |= e
    assert internal == {"odrc.model", "odrc.plant.config", "odrc.plant.hydro"}
    assert external == {"mujoco"}
    # From outside the package, a submodule import also runs the package's __init__.
    node = ast.parse("from .plant.config import X").body[0]
    assert _targets(mods["odrc.model"], node, mods)[0] == {"odrc.plant", "odrc.plant.config"}


# --------------------------------------------------------------------------------------------
# 1. The mathematics and the controllers never import MuJoCo, pymavlink, the plant or hil
# --------------------------------------------------------------------------------------------

_PROBE = """
import importlib, json, sys
importlib.import_module(sys.argv[1])
print(json.dumps(sorted(sys.modules)))
"""


@pytest.mark.parametrize("module", PURE)
def test_a_real_import_loads_no_simulator_link_or_plant(module):
    out = subprocess.run([sys.executable, "-c", _PROBE, module], capture_output=True, text=True,
                         cwd=ROOT, timeout=120)
    assert out.returncode == 0, out.stderr
    loaded = json.loads(out.stdout)
    assert module in loaded  # the import really happened
    bad = [m for m in loaded if any(_within(m, p) for p in FORBIDDEN_EXTERNAL + FORBIDDEN_INTERNAL)]
    assert not bad, f"import {module} loads {bad}"


def _closure(graph, start: str) -> set[str]:
    seen, todo = set(), [n for n in graph if _within(n, start)]
    while todo:
        n = todo.pop()
        if n not in seen:
            seen.add(n)
            todo.extend(graph[n].imports)
    return seen


@pytest.mark.parametrize("module", PURE)
def test_no_path_in_the_source_reaches_a_simulator_link_or_plant(graph, module):
    """Stronger than the real import: lazy imports inside functions count, transitively."""
    reach = _closure(graph, module)
    assert module in reach or any(_within(m, module) for m in reach)
    bad_internal = sorted(m for m in reach if any(_within(m, p) for p in FORBIDDEN_INTERNAL))
    bad_external = sorted(f"{m} imports {x}" for m in reach for x in graph[m].external
                          if x in FORBIDDEN_EXTERNAL)
    assert not bad_internal, f"{module} reaches {bad_internal}"
    assert not bad_external, f"{module} reaches {bad_external}"


# --------------------------------------------------------------------------------------------
# 2. No import cycle
# --------------------------------------------------------------------------------------------


def _cycle_in(graph, members: set[str]) -> list[str]:
    """One closed path through a strongly connected component (for the message)."""
    start = min(members)
    paths = {start: [start]}
    todo = [start]
    while todo:  # breadth-first within the component, back to start
        n = todo.pop(0)
        for m in sorted(graph[n].imports & members):
            if m == start:
                return paths[n] + [start]
            if m not in paths:
                paths[m] = paths[n] + [m]
                todo.append(m)
    return sorted(members)


def import_cycles(graph) -> list[list[str]]:
    names = sorted(graph)
    index = {n: i for i, n in enumerate(names)}
    rows, cols = [], []
    for n in names:
        for m in graph[n].imports:
            rows.append(index[n])
            cols.append(index[m])
    adj = scipy.sparse.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(len(names), len(names)))
    _, labels = connected_components(adj, directed=True, connection="strong")
    groups: dict[int, set[str]] = {}
    for n, lab in zip(names, labels):
        groups.setdefault(lab, set()).add(n)
    return sorted(_cycle_in(graph, g) for g in groups.values() if len(g) > 1)


def _describe(graph, cycle: list[str]) -> str:
    """One cycle, and the rest of its strongly connected component when there is more."""
    text = " -> ".join(cycle)
    rest = sorted(_component_of(graph, cycle[0]) - set(cycle))
    return text + (f"  (same component: {', '.join(rest)})" if rest else "")


def _component_of(graph, start: str) -> set[str]:
    fwd = _closure_exact(graph, start, lambda n: graph[n].imports)
    back = _closure_exact(graph, start, lambda n: {m for m in graph if n in graph[m].imports})
    return fwd & back


def _closure_exact(graph, start: str, nxt) -> set[str]:
    seen, todo = {start}, [start]
    while todo:
        for m in nxt(todo.pop()):
            if m not in seen:
                seen.add(m)
                todo.append(m)
    return seen


def test_cycle_finder_finds_a_cycle_and_only_cycles():
    g = {n: Module(n, pathlib.Path(n), False) for n in "abcde"}
    for a, b in [("a", "b"), ("b", "c"), ("c", "a"), ("c", "d"), ("d", "e")]:
        g[a].imports.add(b)
    assert import_cycles(g) == [["a", "b", "c", "a"]]
    g["c"].imports.discard("a")
    assert import_cycles(g) == []


def test_no_import_cycle_between_modules(graph):
    cycles = [_describe(graph, c) for c in import_cycles(graph)]
    for c in cycles:
        print("import cycle: " + c)
    assert not cycles, "import cycles:\n" + "\n".join(cycles)


# --------------------------------------------------------------------------------------------
# 3. The door between odrc and hil
# --------------------------------------------------------------------------------------------


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _private_uses(mod: Module, mods: dict[str, Module]) -> list[str]:
    """``from odrc.x import _y``, ``import odrc._x``, and ``odrc.x._y`` through a bound name."""
    bad, bound = [], {}
    for node in _import_nodes(mod.tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] == "odrc":
                    if any(_private(p) for p in a.name.split(".")):
                        bad.append(f"line {node.lineno}: import {a.name}")
                    bound[a.asname or a.name.split(".")[0]] = a.asname and a.name or "odrc"
        elif isinstance(node, ast.ImportFrom):
            base = _resolve_relative(mod, node.level, node.module) if node.level else node.module
            if base is None or base.split(".")[0] != "odrc":
                continue
            if any(_private(p) for p in base.split(".")):
                bad.append(f"line {node.lineno}: from {base} import ...")
            for a in node.names:
                if _private(a.name):
                    bad.append(f"line {node.lineno}: from {base} import {a.name}")
                elif f"{base}.{a.name}" in mods:
                    bound[a.asname or a.name] = f"{base}.{a.name}"
    for node in ast.walk(mod.tree):
        if isinstance(node, ast.Attribute):
            chain, cur = [], node
            while isinstance(cur, ast.Attribute):
                chain.append(cur.attr)
                cur = cur.value
            if isinstance(cur, ast.Name) and cur.id in bound and _private(chain[0]):
                bad.append(f"line {node.lineno}: {cur.id}.{'.'.join(reversed(chain))}")
    return sorted(set(bad))


def test_private_name_finder_sees_the_three_forms():
    mods = {n: Module(n, pathlib.Path(n), p) for n, p in
            [("odrc", True), ("odrc.cli", False), ("hil", True), ("hil.x", False)]}
    src = ("from odrc.cli import _add_scenario, main\nimport odrc.cli as c\nfrom odrc import cli\n"
           "c._hidden()\ncli.public()\ncli._other\nodrc.cli.__name__\n")
    mod = Module("hil.x", pathlib.Path("x"), False, tree=ast.parse(src))
    bad = _private_uses(mod, mods)
    assert [b.split(": ")[1] for b in bad] == ["from odrc.cli import _add_scenario", "c._hidden", "cli._other"]


def test_hil_uses_only_public_names_of_odrc(graph):
    bad = {n: _private_uses(m, graph) for n, m in graph.items() if _within(n, "hil")}
    bad = {n: b for n, b in bad.items() if b}
    assert not bad, "private odrc names used in hil:\n" + "\n".join(
        f"{n}: {x}" for n, b in sorted(bad.items()) for x in b)


def test_odrc_reaches_hil_only_where_the_command_line_is_put_together(graph):
    users = sorted(n for n, m in graph.items() if _within(n, "odrc") and any(_within(x, "hil") for x in m.imports))
    assert users, "no odrc module imports hil: the allowed list is stale"
    stray = [u for u in users if u not in ODRC_MODULES_THAT_MAY_IMPORT_HIL]
    assert not stray, f"odrc modules that import hil outside the command line: {stray}"


def test_hil_depends_on_odrc_in_one_direction(graph):
    """No hil module is imported by an odrc module other than the command-line ones, and no
    chain of imports leads from the plant or the run loop back into hil."""
    for start in ("odrc.plant", "odrc.runner", "odrc.recorder", "odrc.metrics"):
        if not any(_within(n, start) for n in graph):
            continue
        reach = _closure(graph, start)
        assert not [m for m in reach if _within(m, "hil")], f"{start} reaches hil"
