"""`companion sim` contract (DESIGN.md §8), through the real console entry point."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from companion.runtime.metrics import METRIC_KEYS

REPO = Path(__file__).resolve().parents[2]


def companion(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "companion.cli", *args], cwd=REPO, capture_output=True,
                          text=True, timeout=timeout)


def test_that_sim_json_prints_one_object_with_every_contract_key(tmp_path):
    r = companion("sim", "--profile", "ideal", "--trajectory", "hover", "--duration", "20", "--seed", "3",
                  "--json", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    m = json.loads(r.stdout)  # exactly one JSON document on stdout
    assert set(METRIC_KEYS) <= set(m)
    assert m["exit"] == "completed" and m["seed"] == 3 and m["profile"] == "ideal"
    assert m["window_start_s"] == 10.0 and m["duration_s"] == pytest.approx(20.0, abs=0.02)
    assert m["load_rmse_m"] < 0.005
    pngs = sorted(p.name for p in tmp_path.glob("*.png"))
    assert len(pngs) == 6 and all((tmp_path / p).stat().st_size > 10_000 for p in pngs)


def test_that_an_unknown_config_key_is_an_error_naming_the_key(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[gains]\nk_qq = 3.0\n")
    r = companion("sim", "--profile", "ideal", "--config", str(bad), "--json")
    assert r.returncode == 2
    assert "gains.k_qq" in r.stderr and "k_q" in r.stderr
    assert r.stdout == ""
    assert bad.read_text() == "[gains]\nk_qq = 3.0\n"  # never rewritten


def test_that_an_unknown_profile_lists_the_available_ones():
    r = companion("sim", "--profile", "paperlab")
    assert r.returncode == 2
    assert "paper-lab" in r.stderr


def test_that_a_duration_shorter_than_two_blends_is_a_clear_error():
    r = companion("sim", "--profile", "ideal", "--trajectory", "circle", "--duration", "3")
    assert r.returncode == 2
    assert "duration" in r.stderr and "Traceback" not in r.stderr


def test_vehicle_commands_without_a_vehicle_fail_clearly_and_fast(tmp_path):
    import time

    t0 = time.monotonic()
    r = companion("arm", "--url", "udpin:127.0.0.1:14799", "--timeout", "0.5")
    assert r.returncode == 3 and "no vehicle" in r.stderr and "14799" in r.stderr
    assert time.monotonic() - t0 < 10


def test_plot_of_a_file_that_is_not_a_flight_log_names_it(tmp_path):
    bad = tmp_path / "notes.mcap"
    bad.write_text("hello")
    r = companion("plot", str(bad), "--out", str(tmp_path / "fig"))
    assert r.returncode == 2 and "not an MCAP flight log" in r.stderr and "notes.mcap" in r.stderr
