"""The layers run one way (README "Layout"; pyproject.toml [tool.importlinter]):
slungload_tools → companion | sim_bridge → slungload_core, companion's own layers inside it,
control and trajectory pure.  Checked by import-linter, shown to fail when a forbidden import
is added, and by the flight app's real imports in a fresh interpreter."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
PACKAGES = ("slungload_core", "companion", "sim_bridge", "slungload_tools")
LINT_IMPORTS = str(Path(sys.executable).with_name("lint-imports"))


def contracts() -> dict[str, str]:
    """{id: name} of the contracts in pyproject.toml."""
    data = tomllib.loads((REPO / "pyproject.toml").read_text())
    return {c["id"]: c["name"] for c in data["tool"]["importlinter"]["contracts"]}


def lint_imports(root: Path) -> subprocess.CompletedProcess:
    return subprocess.run([LINT_IMPORTS, "--no-cache", "--config", str(root / "pyproject.toml")],
                          cwd=root, capture_output=True, text=True, timeout=120,
                          env={"PYTHONPATH": str(root), "PATH": "/usr/bin:/bin"})


def broken(output: str) -> set[str]:
    """The names of the contracts import-linter reports BROKEN (names wrap over lines)."""
    flat = re.sub(r"\s*\n\s*", " ", output)
    return {name for name in contracts().values() if f"{name} BROKEN" in flat}


def test_that_every_import_contract_holds_on_this_tree():
    r = lint_imports(REPO)
    assert r.returncode == 0, r.stdout + r.stderr
    m = re.search(r"Contracts: (\d+) kept, (\d+) broken", r.stdout)
    assert m and int(m[1]) == len(contracts()) >= 4 and int(m[2]) == 0, r.stdout


@pytest.fixture(scope="module")
def tree_copy(tmp_path_factory):
    root = tmp_path_factory.mktemp("layers")
    for pkg in PACKAGES:
        shutil.copytree(REPO / pkg, root / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(REPO / "pyproject.toml", root / "pyproject.toml")
    return root


@pytest.mark.parametrize("module, line, contract", [
    ("companion/runtime/app.py", "import sim_bridge.plant", "layers"),
    ("companion/runtime/flight.py", "from slungload_tools import sim", "layers"),
    ("sim_bridge/bridge.py", "import companion.mocap.input", "layers"),
    ("slungload_core/frames.py", "import companion.control", "layers"),
    ("companion/control/types.py", "import companion.runtime.clock", "companion-layers"),
    ("companion/mocap/input.py", "import companion.link", "companion-layers"),
    ("companion/control/slungload.py", "import time", "pure"),
    ("companion/trajectory/segment.py", "import socket", "pure"),
    ("companion/runtime/recorder.py", "import matplotlib", "flight-deps"),
])
def test_that_a_forbidden_import_breaks_its_contract(tree_copy, module, line, contract):
    path = tree_copy / module
    original = path.read_text()
    path.write_text(original + f"\n{line}  # added by the test\n")
    try:
        r = lint_imports(tree_copy)
    finally:
        path.write_text(original)
    assert r.returncode != 0, r.stdout
    assert contracts()[contract] in broken(r.stdout), r.stdout


def test_that_importing_the_flight_app_loads_nothing_of_the_simulator_or_the_tools():
    code = ("import json, sys; import companion.runtime.app, companion.cli, companion.link; "
            "print(json.dumps(sorted(sys.modules)))")
    r = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    loaded = json.loads(r.stdout)
    assert "companion.runtime.flight" in loaded and "slungload_core.config" in loaded
    leaked = [m for m in loaded if m.split(".")[0] in ("sim_bridge", "slungload_tools", "matplotlib",
                                                        "rosbags", "mavsdk")]
    assert leaked == []


def import_graph(root: Path) -> dict[str, list[str]]:
    """{module: modules it imports} of the four packages under root (grimp, in a fresh
    interpreter so that it finds root's copy), imports under TYPE_CHECKING left out."""
    code = ("import json, sys, grimp; g = grimp.build_graph(*sys.argv[1:], exclude_type_checking_imports=True, "
            "cache_dir=None); print(json.dumps({m: sorted(g.find_modules_directly_imported_by(m)) "
            "for m in g.modules}))")
    r = subprocess.run([sys.executable, "-c", code, *PACKAGES], cwd=root, capture_output=True, text=True,
                       timeout=120, env={"PYTHONPATH": str(root), "PATH": "/usr/bin:/bin"})
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def _cycles(adj: dict[str, list[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    for root in sorted(adj):
        if root in index:
            continue
        work = [(root, 0)]
        while work:
            v, i = work.pop()
            if i == 0:
                index[v] = low[v] = len(index)
                stack.append(v)
                on_stack.add(v)
            for j in range(i, len(adj[v])):
                w = adj[v][j]
                if w not in index:
                    work += [(v, j + 1), (w, 0)]
                    break
                if w in on_stack:
                    low[v] = min(low[v], index[w])
            else:
                if low[v] == index[v]:
                    comp = []
                    while True:
                        w = stack.pop()
                        on_stack.discard(w)
                        comp.append(w)
                        if w == v:
                            break
                    if len(comp) > 1:
                        found.append(sorted(comp))
                if work:
                    parent = work[-1][0]
                    low[parent] = min(low[parent], low[v])
    return found


def test_that_no_modules_import_each_other_in_a_cycle():
    graph = import_graph(REPO)
    assert len(graph) > 100 and "companion.runtime.app" in graph
    assert _cycles(graph) == []


def test_that_the_cycle_finder_finds_a_cycle(tree_copy):
    path = tree_copy / "companion/runtime/clock.py"
    original = path.read_text()
    path.write_text(original + "\nimport companion.runtime.app  # added by the test\n")
    try:
        graph = import_graph(tree_copy)
    finally:
        path.write_text(original)
    cycles = _cycles(graph)
    assert any({"companion.runtime.app", "companion.runtime.clock"} <= set(c) for c in cycles), cycles
