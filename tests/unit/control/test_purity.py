"""companion.control stays pure (DESIGN.md §2, STYLE.md): no I/O, no middleware, no clocks, no threads.

Two checks: importing every module under companion/control in a fresh interpreter pulls in none
of the I/O or concurrency packages, and no source file there mentions the clock or I/O calls.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[3]
CONTROL = REPO / "companion" / "control"
FORBIDDEN_MODULES = ("zenoh", "pymavlink", "mavsdk", "asyncio", "socket", "threading")
FORBIDDEN_TEXT = ("import time", "from time", "perf_counter", "open(", "print(")
FORBIDDEN_IMPORTS = {"time", "datetime", "threading", "asyncio", "socket", "zenoh", "pymavlink", "mavsdk",
                     "subprocess", "multiprocessing", "logging"}

PROBE = r"""
import importlib, json, pkgutil, sys
import companion.control as pkg
names = sorted(m.name for m in pkgutil.iter_modules(pkg.__path__))
for n in names:
    importlib.import_module("companion.control." + n)
bad = sorted(m for m in sys.modules if m.split(".")[0] in {forbidden})
print(json.dumps({{"modules": names, "bad": bad}}))
"""


def sources() -> list[Path]:
    files = sorted(CONTROL.rglob("*.py"))
    assert len(files) >= 7, files  # __init__, attitude, desired, jet, quad_only, slungload, types
    return files


def test_that_importing_all_of_companion_control_pulls_in_no_io_or_concurrency_modules():
    code = PROBE.format(forbidden=repr(set(FORBIDDEN_MODULES)))
    proc = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=60,
                          env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"})
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert {"attitude", "desired", "jet", "quad_only", "slungload", "types"} <= set(result["modules"])
    assert result["bad"] == []


@pytest.mark.parametrize("path", sources(), ids=lambda p: p.name)
def test_that_control_sources_mention_no_clock_or_io_calls(path):
    text = path.read_text(encoding="utf-8")
    found = [s for s in FORBIDDEN_TEXT if s in text]
    assert found == [], f"{path.relative_to(REPO)} contains {found}"


@pytest.mark.parametrize("path", sources(), ids=lambda p: p.name)
def test_that_control_sources_import_no_clock_io_or_concurrency_module(path):
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            imported |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            imported.add(node.module.split(".")[0])
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "__import__":
            imported.add("__import__")
    assert imported & (FORBIDDEN_IMPORTS | {"__import__"}) == set(), f"{path.name} imports {imported}"
