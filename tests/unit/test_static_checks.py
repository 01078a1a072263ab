"""The lint gates of issue #10, run by the test command (`python3 dev.py test`) and so by CI:
ruff (pyflakes, bugbear, imports, blind except) and mypy (strict on control, trajectory,
geometry and frames) as configured in pyproject.toml report nothing.  The import contracts
are tests/unit/test_layers.py."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent


def run(tool: str, *args: str) -> subprocess.CompletedProcess:
    exe = BIN / tool
    if not exe.exists():
        pytest.fail(f"{tool} is not installed in {BIN}: it is in the [test] extra (python3 dev.py test installs it)")
    return subprocess.run([str(exe), *args], cwd=REPO, capture_output=True, text=True, timeout=600)


def test_that_ruff_finds_nothing():
    r = run("ruff", "check", "--no-cache", "--output-format", "concise")
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-2000:]


def test_that_mypy_finds_nothing():
    r = run("mypy", "--no-incremental")
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-2000:]
    m = re.search(r"no issues found in (\d+) source files", r.stdout)
    assert m and int(m[1]) > 100, r.stdout  # it checked the four packages, not an empty selection


def test_that_the_gates_can_fail(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("import os\n\n\ndef f(x: int) -> str:\n    try:\n        return x\n    except Exception:\n"
                   "        return ''\n")
    r = run("ruff", "check", "--no-cache", "--output-format", "concise", str(bad))
    assert r.returncode == 1 and "F401" in r.stdout and "BLE001" in r.stdout, r.stdout
    r = run("mypy", "--no-incremental", str(bad))
    assert r.returncode == 1 and "Incompatible return value type" in r.stdout, r.stdout
