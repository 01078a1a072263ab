"""An in-process profile (estimation.source = "truth") is refused by the real-time commands.

Found in issue #13: `companion sitl --profile ideal --trajectory hover` crashed at 45° tilt in
goto_start (t = 11.05 s). The companion cannot read a real bridge's plant state: it flew the
mocap estimate, over the 45 Hz [link] (not the profile's link_rate 0 = every control step),
without prediction, with the ideal profile's steep finite-time gains (p = 1.5, k_R = 6) -- a
limit cycle of ±2 rad/s at 3° tilt from the take-off on, growing to ±6 rad/s. `companion sitl`
and `companion run`/`track` must refuse such a config at start, in one line naming the key.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest

from companion.runtime.controller_setup import check_realtime
from slungload_core.config import ConfigError, load_config, profile_path

REPO = Path(__file__).resolve().parents[3]


def companion(*args: str, timeout: float = 60.0) -> tuple[subprocess.CompletedProcess, float]:
    t0 = time.monotonic()
    r = subprocess.run([sys.executable, "-m", "companion.cli", *args], cwd=REPO, capture_output=True,
                       text=True, timeout=timeout)
    return r, time.monotonic() - t0


@pytest.mark.parametrize("profile", ["ideal", "theory"])
def test_that_an_in_process_profile_is_refused_for_real_time(profile):
    with pytest.raises(ConfigError, match=r"estimation\.source"):
        check_realtime(load_config([profile_path(profile)]))


def test_that_the_arena_profile_passes():
    check_realtime(load_config([profile_path("paper-lab")]))  # no exception: mocap estimate


def test_that_sitl_refuses_the_ideal_profile_before_starting_the_bridge(tmp_path):
    out = tmp_path / "out"
    r, wall = companion("sitl", "--profile", "ideal", "--trajectory", "hover", "--speed", "3", "--json",
                        "--mavlink-port", "15997", "--zenoh-port", "17997", "--out", str(out))
    assert r.returncode == 2, (r.returncode, r.stderr[-800:])
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "estimation.source" in lines[0], r.stderr
    assert r.stdout == ""
    assert not (out / "bridge.log").exists() and not (out / "flight.mcap").exists()
    assert wall < 30.0, wall  # refused at start (a flight takes ~15 s at 3x before it crashes)


def test_that_track_refuses_an_overlay_asking_for_truth(tmp_path):
    over = tmp_path / "truth.toml"
    over.write_text('[estimation]\nsource = "truth"\n', encoding="utf-8")
    r, _ = companion("track", "--trajectory", "hover", "--duration", "10", "--config", str(over),
                     "--log", str(tmp_path / "f.mcap"), timeout=30.0)
    assert r.returncode == 2, (r.returncode, r.stderr[-800:])
    assert "estimation.source" in r.stderr and not (tmp_path / "f.mcap").exists()
