"""Issue #11 item 5: commands a person reads.

`companion status` as a table against a real sim-bridge process (rows present, values equal to
its ``--json`` object), `arm` / `disarm` answers in words, preflight problems and mocap problems
that name their fix (companion.hints), and the progress line of `companion sitl` (on stderr,
also with ``--json``, whose stdout stays one JSON object). The fast tests check the hint table,
the refusal words and `Progress` on their own.

Ports: MAVLink 15311-15315 (+40 bound by the bridge), zenoh 7631-7633 and 7639 (nobody).
"""

from __future__ import annotations

import io
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from companion.cli_common import Progress, phase_line
from companion.cli_status import refusal, status_rows, status_table
from companion.hints import HINTS, Hint, fix_text, hint_text
from companion.link import LinkError

VENV_BIN = Path(sys.executable).parent
REPO = Path(__file__).resolve().parents[2]


# ---------------------------------------------------------------------------- fast


def _dummy(h: Hint) -> dict:
    return {f: 1.5 if f in ("timeout", "age", "wait", "max_age", "min_s") else f"<{f}>" for f in h.fields()}


def test_that_every_hint_formats_and_names_a_fix_for_each_autopilot():
    assert len(HINTS) >= 15
    for key, h in HINTS.items():
        assert h.key == key
        for ap in (None, "px4", "ardupilot"):
            text = hint_text(key, ap, **_dummy(h))
            problem, sep, fix = text.partition(": ")
            assert sep and problem and len(fix) >= 20, (key, ap, text)
            assert "{" not in text and "}" not in text, (key, text)  # every field filled


def test_that_the_known_fixes_name_the_parameter_or_action():
    assert "set GUID_OPTIONS = 8" in hint_text("guid_options", "ardupilot", value=0, fixed=8)
    assert "set GUID_OPTIONS = 12" in hint_text("guid_options", "ardupilot", value=4, fixed=12)
    hb = hint_text("no_heartbeat", url="udpin:127.0.0.1:14540", port="14540", timeout=5.0)
    for words in ('link.url = "udpin:127.0.0.1:14540"', "port 14540", "mavlink start", "-o 14540",
                  "SERIALn_PROTOCOL = 2"):
        assert words in hb, words
    loss = hint_text("px4_offboard_loss", loss_t=1.0, action=0, action_name="Position mode")
    assert "COM_OF_LOSS_T" in loss and "COM_OBL_RC_ACT = 4" in loss
    nm = hint_text("no_mocap", connect="tcp/127.0.0.1:7447", key="mocap/<body>/pose", wait=1.0,
                   namespace="mocap", key_style="ros2dds")
    assert "companion mocap-bridge" in nm and 'mocap.connect = "tcp/127.0.0.1:7447"' in nm
    wb = hint_text("wrong_body", body="quad", which="quad_body", seen="mocap/cf1/pose", bodies="cf1")
    assert "mocap.quad_body" in wb and "cf1" in wb
    assert "companion kill" in fix_text("disarm_in_air")
    assert "Preflight Fail" in fix_text("arm_denied", "px4") and "PreArm" in fix_text("arm_denied", "ardupilot")
    with pytest.raises(KeyError, match="known: "):
        hint_text("no_such_hint")


def test_that_a_disarm_refused_in_the_air_says_so_with_the_ack_and_the_fix():
    exc = LinkError("disarm: vehicle refused MAV_CMD_COMPONENT_ARM_DISARM with MAV_RESULT_TEMPORARILY_REJECTED; "
                    "it says: Disarming denied: not landed", result="MAV_RESULT_TEMPORARILY_REJECTED",
                    statustext="Disarming denied: not landed")
    text, fix = refusal("disarm", exc, {"landed_state": "in_air", "armed": True}, "px4")
    assert text.startswith("disarm refused: vehicle is in the air (ACK TEMPORARILY_REJECTED)"), text
    assert "Disarming denied: not landed" in text and "companion kill" in fix
    ardu = LinkError("disarm: vehicle refused MAV_CMD_COMPONENT_ARM_DISARM with MAV_RESULT_FAILED",
                     result="MAV_RESULT_FAILED")
    text, _ = refusal("disarm", ardu, {"landed_state": "in_air", "armed": True}, "ardupilot")
    assert text == "disarm refused: vehicle is in the air (ACK FAILED)"
    arm = LinkError("arm: refused", result="MAV_RESULT_TEMPORARILY_REJECTED", statustext="Preflight Fail: baro")
    text, fix = refusal("arm", arm, {"landed_state": "on_ground", "armed": False}, "px4")
    assert "arm refused: the vehicle refused to arm (ACK TEMPORARILY_REJECTED)" in text and "Preflight Fail" in fix
    late = LinkError("arm: accepted, but the heartbeat still shows disarmed after 2.5 s")
    text, fix = refusal("arm", late, None, "px4")
    assert "accepted, but the heartbeat still shows disarmed" in text and "companion status" in fix


class _Clock:
    """A flight clock running ``rate`` x the wall clock."""

    def __init__(self, rate: float) -> None:
        self.rate, self.m0 = rate, time.monotonic()

    def __call__(self) -> float:
        return 100.0 + self.rate * (time.monotonic() - self.m0)


def test_that_the_progress_line_prints_periodically_with_the_track_share_and_real_time_factor():
    buf = io.StringIO()
    p = Progress("sitl", track_s=40.0, stream=buf, tty=False, period_s=0.05)
    clock = _Clock(2.0)
    p.attach_clock(clock)
    p.on_phase(clock(), "takeoff")
    with p:
        time.sleep(0.3)
        p.on_phase(clock() - 12.0, "track")  # the track started 12 s of flight time ago
        time.sleep(0.3)
    lines = buf.getvalue().splitlines()
    ticks = [ln for ln in lines if ln.startswith("sitl: ")]
    assert 6 <= len(ticks) <= 14 and p.lines == len(ticks), lines   # ~12 at 0.05 s over 0.6 s
    assert "companion: t =     0.0 s  takeoff: taking off" in lines
    last = ticks[-1]
    m = re.match(r"sitl: t = ([\d.]+) / 40\.0 s \((\d+) %\), phase track, ([\d.]+)x real time, ETA (\d+) s", last)
    assert m, last
    tt, pct, rtf, eta = float(m[1]), int(m[2]), float(m[3]), int(m[4])
    assert 12.0 <= tt <= 13.5 and pct == round(100 * tt / 40) and 1.8 <= rtf <= 2.2
    assert abs(eta - (40.0 - tt) / rtf) <= 1.0
    assert "\r" not in buf.getvalue()


def test_that_on_a_tty_the_progress_line_is_redrawn_in_place_and_cleared():
    buf = io.StringIO()
    p = Progress("bench", stream=buf, tty=True, period_s=0.05)
    p.stage("timing plant steps")
    with p:
        time.sleep(0.3)
    out = buf.getvalue()
    assert out.count("\r\x1b[K") >= 5 and out.count("\n") == 1            # only the stage message ends a line
    assert "bench: timing plant steps, 0 s elapsed" in out and out.endswith("\r\x1b[K")


def test_that_quiet_progress_prints_no_messages_and_phase_lines_are_words():
    buf = io.StringIO()
    p = Progress("sitl", stream=buf, tty=False, period_s=10.0, quiet=True)
    p("hello")
    p.on_phase(3.0, "goto_start")
    assert buf.getvalue() == ""
    assert phase_line(12.34, "track") == "t =    12.3 s  track: following the trajectory"


def test_that_the_status_table_has_a_row_for_each_part_and_the_problems_in_words():
    r = {"armed": False, "mode": "hold", "landed_state": "on_ground", "battery_v": 8.4, "battery_remaining": 0.87,
         "heartbeat_age_s": 0.2, "failsafe": False, "altitude_m": 0.0,
         "preflight": [hint_text("guid_options", "ardupilot", value=0, fixed=8)], "statustexts": [],
         "vehicle": {"autopilot": "ardupilot", "sysid": 1, "compid": 1, "firmware": "4.5.7"},
         "link": {"url": "udpin:127.0.0.1:14540", "backend": "pymavlink", "rate_hz": 45.0, "budget_bytes_s": 2800.0,
                  "stream_bytes_s": 2295.0, "measured": {"over_s": 1.0, "heartbeats_per_s": 1.0,
                                                         "bytes_in_per_s": 900.0, "setpoints_sent": 0}},
         "params": {"GUID_OPTIONS": 0.0, "GUID_TIMEOUT": 3.0},
         "mocap": {"connect": "tcp/127.0.0.1:7447", "key": "mocap/<body>/pose", "listened_s": 1.0, "frames": 0,
                   "bodies": {"quad": {"role": "quad", "rate_hz": 0.0, "received": 0, "accepted": 0, "age_s": None},
                              "load": {"role": "load", "rate_hz": 0.0, "received": 0, "accepted": 0, "age_s": None}},
                   "keys_seen": {}, "rejected": {}, "problems": ["no mocap samples ...: is `companion mocap-bridge` ..."]}}
    rows = dict(status_rows(r))
    assert rows["battery"] == "8.40 V, 87 %" and rows["armed"] == "no" and rows["mode"] == "hold"
    assert "GUID_TIMEOUT = 3 s" in rows["on loss"]
    assert rows["mocap"].startswith("no mocap: nothing on tcp/127.0.0.1:7447 (key mocap/<body>/pose)")
    assert "set GUID_OPTIONS = 8" in rows["problem"]
    text = status_table(r)
    col = max(len(k) for k, _ in status_rows(r)) + 2
    assert all(ln[col - 2:col] == "  " and ln[col] != " " for ln in text.splitlines()), text  # one value column
    assert "companion mocap-bridge" in text and len(text.splitlines()) == len(status_rows(r))


# ---------------------------------------------------------------------------- a real sim-bridge


def _companion(*args: str, env: dict | None = None, timeout: float = 60.0) -> subprocess.CompletedProcess:
    exe = VENV_BIN / "companion"
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "companion.cli"]
    return subprocess.run(cmd + list(args), capture_output=True, text=True, timeout=timeout, cwd=REPO,
                          env={**os.environ, **(env or {})})


class _Bridge:
    def __init__(self, tmp: Path, *, autopilot: str, remote: int, zenoh: int, params: str = "") -> None:
        self.tmp, self.remote, self.zenoh = tmp, remote, zenoh
        tmp.mkdir(parents=True, exist_ok=True)
        args = [sys.executable, "-m", "sim_bridge.cli", "run", "--autopilot", autopilot, "--start", "landed",
                "--truth-dir", str(tmp / "truth"), "--zenoh-listen", f"tcp/127.0.0.1:{zenoh}",
                "--mavlink-bind-base", str(remote + 40), "--mavlink-remote-base", str(remote)]
        if params:
            (tmp / "params.toml").write_text(f"[bridge]\npersonality = \"{autopilot}\"\nparams = {{ {params} }}\n")
            args += ["--config", str(tmp / "params.toml")]
        self.log = (tmp / "bridge.log").open("w")
        self.proc = subprocess.Popen(args, cwd=REPO, stdout=self.log, stderr=subprocess.STDOUT, start_new_session=True)
        deadline = time.monotonic() + 30.0
        while "vehicle(s)" not in (tmp / "bridge.log").read_text():
            assert self.proc.poll() is None and time.monotonic() < deadline, (tmp / "bridge.log").read_text()
            time.sleep(0.05)

    def config(self, name: str = "c.toml", **mocap: str) -> str:
        mocap = {"connect": f"tcp/127.0.0.1:{self.zenoh}", **mocap}
        extra = "".join(f'{k} = "{v}"\n' for k, v in mocap.items())
        path = self.tmp / name
        path.write_text(f'[link]\nurl = "udpin:127.0.0.1:{self.remote}"\n[mocap]\n{extra}')
        return str(path)

    def stop(self) -> None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGINT)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()
        self.log.close()


@pytest.fixture(scope="module")
def px4(tmp_path_factory):
    b = _Bridge(tmp_path_factory.mktemp("px4"), autopilot="px4", remote=15311, zenoh=7631)
    yield b
    b.stop()


def _rows(text: str) -> dict[str, str]:
    out = {}
    for ln in text.splitlines():
        label, _, value = ln.partition("  ")
        out[label.strip() or f"_{len(out)}"] = value.strip()
    return out


@pytest.mark.slow
@pytest.mark.sitl
@pytest.mark.timeout(120)
def test_that_status_prints_a_table_whose_values_are_those_of_its_json(px4):
    cfg = px4.config()
    t0 = time.monotonic()
    r = _companion("status", "--config", cfg)
    wall = time.monotonic() - t0
    assert r.returncode == 0, r.stderr
    rows = _rows(r.stdout)
    for label in ("vehicle", "mode", "armed", "landed", "battery", "on loss", "link", "mocap quad", "mocap load",
                  "preflight"):
        assert label in rows, (label, r.stdout)
    widths = {ln.index(v) for ln, v in zip(r.stdout.splitlines(), rows.values(), strict=True)}
    assert len(widths) == 1, r.stdout                        # aligned: every value starts in one column
    j = _companion("status", "--config", cfg, "--json")
    assert j.returncode == 0, j.stderr
    lines = j.stdout.strip().splitlines()
    assert len(lines) == 1
    d = json.loads(lines[0])
    for key in ("armed", "mode", "landed_state", "battery_v", "battery_remaining", "heartbeat_age_s", "failsafe",
                "altitude_m", "preflight", "statustexts", "vehicle", "link", "mocap", "params"):
        assert key in d, key
    v = d["vehicle"]
    assert rows["vehicle"] == f"{v['autopilot']}, sysid {v['sysid']} compid {v['compid']}, firmware {v['firmware']}"
    assert (v["autopilot"], v["sysid"], v["firmware"]) == ("px4", 1, "1.15.0")
    assert rows["mode"] == d["mode"] == "hold" and rows["armed"] == "no" and d["armed"] is False
    assert rows["landed"] == d["landed_state"] == "on_ground"
    volts, pct = re.match(r"([\d.]+) V, (\d+) %", rows["battery"]).groups()
    assert abs(float(volts) - d["battery_v"]) < 0.05 and int(pct) == round(d["battery_remaining"] * 100)
    assert f"COM_OF_LOSS_T = {d['params']['COM_OF_LOSS_T']:g} s" in rows["on loss"]
    assert f"setpoints {d['link']['rate_hz']:g} Hz" in rows["link"] and f"budget {d['link']['budget_bytes_s']:.0f} B/s" \
        in rows["link"]
    hb = float(re.search(r"measured over [\d.]+ s: ([\d.]+) heartbeats/s", rows["link"])[1])
    assert 0.5 <= hb <= 3.0 and 0.5 <= d["link"]["measured"]["heartbeats_per_s"] <= 3.0    # 1 Hz heartbeat
    assert rows["preflight"].startswith("ok") and d["preflight"] == []
    for role in ("quad", "load"):
        hz = float(re.search(r'"' + role + r'" ([\d.]+) Hz', rows[f"mocap {role}"])[1])
        b = d["mocap"]["bodies"][role]
        assert 70.0 <= hz <= 130.0 and 70.0 <= b["rate_hz"] <= 130.0, (hz, b)          # paper-lab mocap 100 Hz
        assert b["accepted"] >= 50 and b["age_s"] < 0.1
    assert wall < 15.0


@pytest.mark.slow
@pytest.mark.sitl
@pytest.mark.timeout(120)
def test_that_arm_and_disarm_answer_in_words_and_the_vehicle_did_it(px4):
    cfg = px4.config()
    r = _companion("arm", "--config", cfg)
    assert r.returncode == 0, r.stderr
    first, second = r.stdout.splitlines()[:2]
    m = re.fullmatch(r"armed: vehicle accepted \(COMMAND_ACK ACCEPTED\) in ([\d.]+) s", first)
    assert m and float(m[1]) < 5.0, first
    assert second.startswith("mode hold, armed yes, landed on_ground, battery "), second
    r = _companion("disarm", "--config", cfg)
    assert r.returncode == 0, r.stderr
    assert re.fullmatch(r"disarmed: vehicle accepted \(COMMAND_ACK ACCEPTED\) in [\d.]+ s", r.stdout.splitlines()[0])
    assert "armed no" in r.stdout.splitlines()[1]
    j = json.loads(_companion("status", "--config", cfg, "--json").stdout)
    assert j["armed"] is False


@pytest.mark.slow
@pytest.mark.sitl
@pytest.mark.timeout(120)
def test_that_a_wrong_body_name_lists_the_bodies_seen_no_mocap_names_the_bridge_and_a_wrong_namespace_says_so(px4):
    r = _companion("status", "--config", px4.config("wrong.toml", quad_body="cf1"), "--json")
    d = json.loads(r.stdout)
    probs = d["mocap"]["problems"]
    assert len(probs) == 1 and "mocap.quad_body" in probs[0] and "mocap/quad/pose" in probs[0], probs
    assert d["mocap"]["bodies"]["cf1"]["accepted"] == 0 and d["mocap"]["bodies"]["load"]["accepted"] >= 50
    r = _companion("status", "--config", px4.config("none.toml", connect="tcp/127.0.0.1:7639"))
    assert r.returncode == 0, r.stderr
    rows = _rows(r.stdout)
    assert rows["mocap"].startswith("no mocap: nothing on tcp/127.0.0.1:7639 (key mocap/*/pose)"), r.stdout
    assert "companion mocap-bridge" in rows["problem"] and 'mocap.connect = "tcp/127.0.0.1:7639"' in rows["problem"]
    d = json.loads(_companion("status", "--config", px4.config("ns.toml", namespace="vicon"), "--json").stdout)
    probs = d["mocap"]["problems"]
    assert len(probs) == 2 and all("mocap.namespace" in p and "vicon/*/pose" in p for p in probs), probs
    assert "arrives as mocap/quad/pose" in probs[0] and "arrives as mocap/load/pose" in probs[1]


@pytest.mark.slow
@pytest.mark.sitl
@pytest.mark.timeout(120)
def test_that_arducopter_without_guid_options_bit3_refuses_to_arm_naming_guid_options_8(tmp_path):
    b = _Bridge(tmp_path, autopilot="ardupilot", remote=15313, zenoh=7632, params="GUID_OPTIONS = 0")
    try:
        r = _companion("arm", "--config", b.config())
        assert r.returncode == 4, (r.stdout, r.stderr)
        assert r.stdout.startswith("arm refused: preflight problems (not sent)"), r.stdout
        assert "GUID_OPTIONS=0" in r.stdout and "set GUID_OPTIONS = 8" in r.stdout and "reboot" in r.stdout
        assert "armed no" in r.stdout
        s = _companion("status", "--config", b.config())
        assert "set GUID_OPTIONS = 8" in _rows(s.stdout)["problem"] and "GUID_TIMEOUT" in _rows(s.stdout)["on loss"]
    finally:
        b.stop()


@pytest.mark.slow
@pytest.mark.sitl
@pytest.mark.timeout(180)
def test_that_sitl_shows_a_progress_line_on_stderr_and_keeps_stdout_one_json_object(tmp_path):
    r = _companion("sitl", "--json", "--no-plots", "--speed", "4", "--trajectory", "hover", "--duration", "8",
                   "--out", str(tmp_path / "out"), "--mavlink-port", "15315", "--zenoh-port", "7633",
                   env={"COMPANION_PROGRESS_S": "1"}, timeout=150)
    lines = r.stdout.splitlines()
    assert len(lines) == 1, r.stdout[:2000]
    m = json.loads(lines[0])
    assert m["exit"] == "completed" and r.returncode == 0, (m["exit"], r.stderr[-2000:])
    ticks = [ln for ln in r.stderr.splitlines() if ln.startswith("sitl: t = ")]
    expected = int(m["wall_s"]) - 3          # one a second once the bridge is up (2-3 s of start-up)
    assert len(ticks) >= max(expected, 3), (m["wall_s"], r.stderr)
    track = [ln for ln in ticks if "phase track" in ln]
    assert track and re.search(r"/ 8\.0 s \(\d+ %\), phase track, [\d.]+x real time, ETA \d+ s", track[0]), ticks
    rtf = [float(x) for x in re.findall(r"([\d.]+)x real time", "\n".join(ticks[-3:]))]
    assert rtf and all(1.0 <= x <= 4.6 for x in rtf), rtf             # asked for 4x (the bridge may slip under load)
    assert "companion: t = " not in r.stderr                         # --json: no phase messages, only the line
