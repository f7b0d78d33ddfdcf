"""The layout's rules, checked on the source: no import circle, and dependencies point one way.

The import graph is built with ``ast`` from every module of the three packages (imports inside
functions count too). The folders holding the paper's mathematics and the offline engines are
found by path, so a module added there is checked without editing this file.
"""

import ast
from pathlib import Path
import subprocess
import sys

import pytest

SRC = Path(__file__).resolve().parents[1] / "ros2_ws" / "src"
PACKAGES = ("heli_msgs_py", "heli_sim", "heli_control")

#: Folders of pure code: the paper's mathematics, the plant, the numerics, the offline engines and
#: the parameter files they read. No rclpy, no ROS message package, no node, tool or bag code.
PURE = ("heli_control.control", "heli_control.estimation", "heli_control.sim",
        "heli_sim.physics", "heli_sim.numerics", "heli_msgs_py.params")
#: What pure code may never depend on (ROS-side folders of the project, and the campaigns'
#: executors and runner, which write through recording).
ROS_SIDE = ("heli_control.nodes", "heli_control.tools", "heli_control.recording",
            "heli_control.graph", "heli_control.campaigns", "heli_sim.nodes",
            "heli_msgs_py.runtime", "heli_msgs_py.wire.codecs",
            "heli_msgs_py.wire.setpoint_codecs", "heli_msgs_py.wire.markers")
#: Top-level names of ROS client libraries and message packages.
ROS_MODULES = ("rclpy", "rosidl_runtime_py", "rosidl_parser", "rpyutils", "std_msgs",
               "geometry_msgs", "nav_msgs", "sensor_msgs", "trajectory_msgs", "rosgraph_msgs",
               "diagnostic_msgs", "visualization_msgs", "builtin_interfaces", "tf2_msgs")


def project_modules() -> dict[str, Path]:
    """Dotted module name -> file, for every module of the three packages."""
    mods = {}
    for pkg in PACKAGES:
        root = SRC / pkg
        for path in sorted((root / pkg).rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            mods[".".join(parts)] = path
    return mods


def import_graph(mods: dict[str, Path]) -> dict[str, set[str]]:
    """Module -> the project modules it imports (a ``from package import module`` counts)."""
    graph = {}
    for name, path in mods.items():
        deps = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                targets = [f"{node.module}.{a.name}" for a in node.names] + [node.module]
            else:
                continue
            for target in targets:
                # the longest project module the target names (itself, or its package)
                while target and target not in mods:
                    target = target.rpartition(".")[0]
                if target and target != name:
                    deps.add(target)
        graph[name] = deps
    return graph


def find_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Every back edge of a depth-first search, as the cycle it closes."""
    state: dict[str, int] = {}
    cycles = []

    def visit(node: str, stack: list[str]) -> None:
        state[node] = 1
        stack.append(node)
        for dep in sorted(graph[node]):
            if state.get(dep) == 1:
                cycles.append(stack[stack.index(dep):] + [dep])
            elif dep not in state:
                visit(dep, stack)
        stack.pop()
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node, [])
    return cycles


def under(module: str, folders) -> bool:
    return any(module == f or module.startswith(f + ".") for f in folders)


@pytest.fixture(scope="module")
def modules() -> dict[str, Path]:
    """Every module of the three packages (see project_modules)."""
    return project_modules()


@pytest.fixture(scope="module")
def graph(modules) -> dict[str, set[str]]:
    """The project's import graph (see import_graph)."""
    return import_graph(modules)


def test_the_graph_sees_the_whole_layout(modules, graph):
    assert len(modules) > 60
    assert graph["heli_control.sim.engines"] >= {"heli_control.sim.closed_loop",
                                                 "heli_control.sim.compiled_loop"}
    assert find_cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == [["a", "b", "c", "a"]]


def test_no_import_cycle(graph):
    assert find_cycles(graph) == []


def test_pure_code_depends_on_nothing_ros_side(graph):
    bad = {m: sorted(d for d in deps if under(d, ROS_SIDE))
           for m, deps in graph.items() if under(m, PURE)}
    assert {m: d for m, d in bad.items() if d} == {}


def test_pure_code_imports_no_ros_module(modules):
    """Every module under the pure folders, imported in a fresh interpreter: no ROS module."""
    pure = sorted(m for m in modules if under(m, PURE))
    assert len(pure) > 25
    code = ("import sys\n" + "".join(f"import {m}\n" for m in pure) +
            f"bad = sorted(m for m in sys.modules if m.split('.')[0] in {ROS_MODULES!r})\n"
            "print(bad)\nsys.exit(1 if bad else 0)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, f"pure code imports ROS: {r.stdout} {r.stderr}"


def test_nothing_but_a_tool_imports_a_tool(graph):
    bad = {m: sorted(d for d in deps if under(d, ("heli_control.tools",)))
           for m, deps in graph.items() if not under(m, ("heli_control.tools",))}
    assert {m: d for m, d in bad.items() if d} == {}


def test_packages_depend_one_way(graph):
    """heli_msgs_py <- heli_sim <- heli_control: a package never imports one above it."""
    rank = {pkg: i for i, pkg in enumerate(PACKAGES)}
    bad = [(m, d) for m, deps in graph.items() for d in deps
           if rank[d.split(".")[0]] > rank[m.split(".")[0]]]
    assert bad == []


def test_every_module_and_class_has_a_docstring(modules):
    missing = []
    for name, path in modules.items():
        tree = ast.parse(path.read_text())
        if not ast.get_docstring(tree):
            missing.append(name)
        missing += [f"{name}.{n.name}" for n in ast.walk(tree)
                    if isinstance(n, ast.ClassDef) and not ast.get_docstring(n)]
    assert missing == []


#: The longest a function may be (lines, its signature and docstring included): beyond it a part
#: of it wants a name of its own.
MAX_FUNCTION_LINES = 80


def test_no_function_is_longer_than_a_screen():
    """Every function in ros2_ws/src: the packages, their launch files and setup scripts."""
    long = []
    for path in sorted(SRC.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                lines = node.end_lineno - node.lineno + 1
                if lines > MAX_FUNCTION_LINES:
                    long.append(f"{path.relative_to(SRC)}:{node.lineno} {node.name}: {lines}")
    assert not long, long


def test_every_script_runs_a_module_that_runs(modules):
    """Each ``python -m MODULE`` of scripts/*.sh names a project module with a ``__main__``
    block (a module without one would make the script exit 0 having done nothing)."""
    scripts = sorted((SRC.parents[1] / "scripts").glob("*.sh"))
    targets = {}
    for script in scripts:
        for line in script.read_text().splitlines():
            words = line.split()
            if not line.lstrip().startswith("#") and "-m" in words and "python" in words[0:2]:
                module = words[words.index("-m") + 1]
                if module.split(".")[0] in PACKAGES:
                    targets.setdefault(module, []).append(script.name)
    assert "heli_control.tools.campaign" in targets and len(targets) >= 5, targets
    bad = {m: s for m, s in targets.items() if m not in modules
           or '__name__ == "__main__"' not in modules[m].read_text()}
    assert bad == {}
