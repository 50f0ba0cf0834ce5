"""The package's shape: no import cycles between modules, msg_adapters knows nothing of the solver,
the solver core imports no ROS, and the linter is clean."""
import ast
import pathlib
import shutil
import subprocess
import sys

import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]
PACKAGES = ("relpose_ros", "msg_adapters")
SOLVER = ("relpose_ros.compiled", "relpose_ros.linalg", "relpose_ros.geometry", "relpose_ros.problem",
          "relpose_ros.local", "relpose_ros.certificate", "relpose_ros.result", "relpose_ros.degeneracy",
          "relpose_ros.robust", "relpose_ros.core")  # bottom to top; imports only downwards, never ROS


def _module_name(path: pathlib.Path) -> str:
    rel = path.relative_to(REPO).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _modules() -> dict[str, pathlib.Path]:
    return {_module_name(p): p for pkg in PACKAGES for p in (REPO / pkg).rglob("*.py")}


def import_graph() -> dict[str, set[str]]:
    """module -> modules of the two packages it imports (module level and inside functions)."""
    mods = _modules()
    graph = {}
    for name, path in mods.items():
        deps = set()
        pkg = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text())):
            targets = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = pkg.split(".")[: len(pkg.split(".")) - (node.level - 1)]
                    base = ".".join(up + ([base] if base else []))
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base for a in node.names]
            for t in targets:
                while t and t not in mods:
                    t = t.rpartition(".")[0]
                if t and t != name:
                    deps.add(t)
        graph[name] = deps
    return graph


def find_cycle(graph: dict[str, set[str]]):
    """One import cycle as a list of modules, or None (iterative DFS)."""
    state, stack = {}, []
    for root in graph:
        if root in state:
            continue
        todo = [(root, iter(sorted(graph[root])))]
        state[root], stack = 1, [root]
        while todo:
            node, it = todo[-1]
            nxt = next(it, None)
            if nxt is None:
                state[node] = 2
                stack.pop()
                todo.pop()
            elif state.get(nxt) == 1:
                return stack[stack.index(nxt):] + [nxt]
            elif nxt not in state:
                state[nxt] = 1
                stack.append(nxt)
                todo.append((nxt, iter(sorted(graph[nxt]))))
    return None


def test_cycle_finder_finds_a_cycle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set(), "c": {"a", "b"}}) is None


def test_no_import_cycles():
    cycle = find_cycle(import_graph())
    assert cycle is None, " -> ".join(cycle)


def test_msg_adapters_depend_on_no_solver_code():
    graph = import_graph()
    bad = {m: sorted(d for d in deps if d.startswith("relpose_ros")) for m, deps in graph.items()
           if m.startswith("msg_adapters")}
    assert not any(bad.values()), bad


def test_solver_core_imports_no_ros():
    ros = ("rclpy", "sensor_msgs", "geometry_msgs", "diagnostic_msgs", "std_msgs", "builtin_interfaces",
           "rcl_interfaces", "msg_adapters")
    offenders = []
    for name, path in _modules().items():
        if not name.startswith(SOLVER):
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            mods = ([a.name for a in node.names] if isinstance(node, ast.Import)
                    else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            offenders += [(name, m) for m in mods if m.split(".")[0] in ros]
    assert not offenders, offenders


def test_ruff_is_clean():
    ruff = shutil.which("ruff", path=str(pathlib.Path(sys.executable).parent))
    assert ruff, "ruff is a test dependency (requirements.txt)"
    out = subprocess.run([ruff, "check", "--output-format", "concise", "."], cwd=REPO, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-1000:]


@pytest.mark.parametrize("layer", SOLVER)
def test_solver_layers_import_only_downwards(layer):
    """A solver layer imports only the layers below it in SOLVER (and the package root)."""
    allowed = list(SOLVER[: SOLVER.index(layer) + 1]) + ["relpose_ros"]
    me = layer
    graph = import_graph()
    bad = sorted((m, d) for m, deps in graph.items() if m.startswith(me + ".") or m == me
                 for d in deps if not any(d == a or d.startswith(a + ".") for a in allowed))
    assert not bad, bad
