"""The package's layout: its layers, imports that point only down, and no import cycle.

Every ``import`` and ``from ... import`` is read from the source (also those inside functions,
which is where cycles used to hide), and importing ``a.b.c`` counts as importing ``a.b`` too, as
Python does. A module may import its own package and the layers below its own (`LAYERS`); an
import of a sibling package of the same layer, or of a layer above, fails the test with the
importing line's module and its target. A cycle fails the test with the modules that form it.
"""

import ast
from pathlib import Path

import afc_drake

PACKAGE_DIR = Path(afc_drake.__file__).resolve().parent


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE_DIR.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def package_modules() -> dict[str, Path]:
    return {module_name(p): p for p in PACKAGE_DIR.rglob("*.py")}


def imported_modules(path: Path, name: str, known: set[str]) -> set[str]:
    """The package's modules that ``path`` (module ``name``) imports, with their parents."""
    is_package = path.name == "__init__.py"
    tree = ast.parse(path.read_text(), filename=str(path))
    targets = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = name.split(".")
                anchor = anchor[: len(anchor) - node.level + (1 if is_package else 0)]
                base = ".".join(anchor + ([base] if base else []))
            targets.add(base)
            # `from pkg import mod` imports the module pkg.mod
            targets.update(f"{base}.{alias.name}" for alias in node.names)
    edges = set()
    for target in targets:
        parts = target.split(".")
        for k in range(1, len(parts) + 1):
            candidate = ".".join(parts[:k])
            if candidate in known and candidate != name:
                edges.add(candidate)
    # A module's own parent packages are imported before it: not an edge of its own.
    return {e for e in edges if not name.startswith(e + ".")}


def import_graph() -> dict[str, set[str]]:
    modules = package_modules()
    known = set(modules)
    return {name: imported_modules(path, name, known) for name, path in modules.items()}


#: The layers, lowest first: a module may import modules of lower layers and of its own package
#: (the longest prefix of its name listed here), never those of a sibling package of the same
#: layer or of a higher layer. docs/architecture.md draws the same picture.
LAYERS = (
    # the framework every block may use, and the generated LCM message types
    ("afc_drake", "afc_drake.jit", "afc_drake.realtime", "afc_drake.yaml_schema",
     "afc_drake.lcm.lcmtypes"),
    ("afc_drake.numerics", "afc_drake.systems"),
    # the robot: its description, model file, parameters
    ("afc_drake.robot",),
    # the controller's rigid-body model and its kinematics
    ("afc_drake.kinematics",),
    # the blocks of Fig. 2, and the LCM wire format
    ("afc_drake.plant", "afc_drake.estimation", "afc_drake.balance", "afc_drake.friction",
     "afc_drake.arm", "afc_drake.lcm.config", "afc_drake.lcm.protocol", "afc_drake.lcm.transport"),
    # blocks built from those
    ("afc_drake.locomotion", "afc_drake.adaptation"),
    # the whole configuration
    ("afc_drake.scenario",),
    # the diagrams
    ("afc_drake.controllers",),
    # reading runs
    ("afc_drake.analysis",),
    # running them: the simulator, the LCM link, the console programs
    ("afc_drake.simulation",),
    ("afc_drake.lcm",),
    ("afc_drake.apps",),
)


def layer_group(name: str, layers=LAYERS) -> tuple[int, str]:
    """(layer index, group) of module ``name``: the longest prefix of it that ``layers`` lists."""
    best = None
    for index, groups in enumerate(layers):
        for group in groups:
            if (name == group or name.startswith(group + ".")) and (best is None or len(group) > len(best[1])):
                best = (index, group)
    if best is None:
        raise AssertionError(f"{name} is in no layer of tests/test_layout.py's LAYERS")
    return best


def upward_imports(graph: dict[str, set[str]], layers=LAYERS, packages=None) -> list[str]:
    """Every import that points up a layer or sideways into a sibling group, as 'a -> b'.

    Importing ``a.b.c`` runs the package ``a.b``'s ``__init__`` too; those import nothing of the
    package (`test_subpackage_init_files_import_nothing_of_the_package`), so a package as a
    target is no edge of the layering."""
    if packages is None:
        packages = {n for n, p in package_modules().items() if p.name == "__init__.py"}
    wrong = []
    for name, targets in sorted(graph.items()):
        layer, group = layer_group(name, layers)
        for target in sorted(targets - packages):
            target_layer, target_group = layer_group(target, layers)
            if target_layer > layer or (target_layer == layer and target_group != group):
                wrong.append(f"{name} -> {target}")
    return wrong


def find_cycle(graph: dict[str, set[str]]):
    """One import cycle as a list of modules (first == last), or None."""
    state = {}
    stack = []

    def visit(node):
        state[node] = "open"
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == "open":
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state:
                cycle = visit(nxt)
                if cycle:
                    return cycle
        stack.pop()
        state[node] = "done"
        return None

    for node in sorted(graph):
        if node not in state:
            cycle = visit(node)
            if cycle:
                return cycle
    return None


def test_the_graph_sees_the_package():
    graph = import_graph()
    assert "afc_drake.plant.station" in graph
    # a known edge, so an empty graph cannot pass the cycle and layer tests
    assert "afc_drake.plant.lugre" in graph["afc_drake.plant.station"]


def test_every_module_is_in_a_layer_and_imports_point_down():
    assert upward_imports(import_graph()) == []


def test_the_layer_check_finds_a_planted_upward_and_sideways_import():
    graph = import_graph()
    graph["afc_drake.plant.station"] = graph["afc_drake.plant.station"] | {"afc_drake.scenario"}
    graph["afc_drake.balance.tsid"] = graph["afc_drake.balance.tsid"] | {"afc_drake.estimation.ekf"}
    assert upward_imports(graph) == ["afc_drake.balance.tsid -> afc_drake.estimation.ekf",
                                     "afc_drake.plant.station -> afc_drake.scenario"]


def test_a_planted_cycle_in_the_package_is_found():
    graph = import_graph()
    graph["afc_drake.robot.description"] = graph["afc_drake.robot.description"] | {"afc_drake.plant.station"}
    cycle = find_cycle(graph)
    assert cycle is not None and "afc_drake.plant.station" in cycle and "afc_drake.robot.description" in cycle


def test_no_module_outside_the_diagrams_looks_a_block_up_by_name():
    for name, path in package_modules().items():
        if not name.startswith("afc_drake.controllers"):
            text = path.read_text()
            for lookup in ("GetSubsystemByName", "HasSubsystemNamed"):
                assert lookup not in text, f"{name} looks a block up by name ({lookup})"


def test_no_import_cycle():
    cycle = find_cycle(import_graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_the_cycle_finder_finds_a_planted_cycle():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert find_cycle(graph) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


def test_subpackage_init_files_import_nothing_of_the_package():
    graph = import_graph()
    for name, path in package_modules().items():
        if path.name == "__init__.py":
            outside = sorted(e for e in graph[name] if not e.startswith(name + "."))
            assert not outside, f"{name} imports {outside}"
