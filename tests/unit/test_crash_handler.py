"""Issue #13 item 2: the top-level handler of every command (slungload_core.crash): an
unexpected exception is one line on stderr naming a crash report file that holds the traceback,
exit 70; Ctrl-C stays 130, a config error 2, argparse's own exits pass."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from slungload_core import crash

LINE = re.compile(r"^(?P<prog>[\w-]+): internal error: (?P<what>[^\n]+) \(crash report: (?P<path>[^\n]+)\)$")


def _deep_failure() -> int:
    return {"a": 1}["missing key\nsecond line"]  # a KeyError with a newline in its message


def test_an_unexpected_exception_is_one_line_a_report_file_and_exit_70(tmp_path, capsys):
    code = crash.run_main("companion", _deep_failure, ["sitl", "--config", "x.toml", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == crash.EXIT_INTERNAL == 70
    lines = err.splitlines()
    assert len(lines) == 1, err
    m = LINE.match(lines[0])
    assert m and m["prog"] == "companion" and m["what"].startswith("KeyError: "), lines[0]
    path = Path(m["path"])
    assert path.parent == tmp_path / "crash"  # the command's --out folder
    text = path.read_text()
    assert "Traceback (most recent call last)" in text and "_deep_failure" in text and "KeyError" in text
    assert "'--config', 'x.toml'" in text and "x.toml (missing)" in text  # argv and the config files
    assert re.search(r"^python 3\.\d+", text, re.M)  # versions


def test_without_an_out_folder_the_report_goes_to_the_xdg_state_dir(tmp_path):
    # a real process (the environment variable is how a user moves the state dir)
    prog = ("import sys; from slungload_core.crash import run_main\n"
            "def f():\n    raise RuntimeError('boom')\n"
            "sys.exit(run_main('sim-bridge', f, ['run']))\n")
    env = {"XDG_STATE_HOME": str(tmp_path / "state"), "HOME": str(tmp_path / "home"), "PATH": "/usr/bin:/bin"}
    p = subprocess.run([sys.executable, "-c", prog], capture_output=True, text=True, env=env, timeout=60,
                       cwd=Path(__file__).resolve().parents[2])
    assert p.returncode == 70, p.stderr
    assert "Traceback" not in p.stderr and len(p.stderr.splitlines()) == 1, p.stderr
    m = LINE.match(p.stderr.strip())
    assert m and m["prog"] == "sim-bridge" and m["what"] == "RuntimeError: boom", p.stderr
    path = Path(m["path"])
    assert path.parent == tmp_path / "state" / "slungload" / "crash" and "RuntimeError: boom" in path.read_text()


def test_an_out_folder_that_cannot_be_written_falls_back_to_the_state_dir(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path / "state"))
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    code = crash.run_main("companion", _deep_failure, [], out_dir=blocker)
    m = LINE.match(capsys.readouterr().err.strip())
    assert code == 70 and m is not None
    assert Path(m["path"]).parent == tmp_path / "state" / "slungload" / "crash"


def test_ctrl_c_is_130_and_system_exit_passes(capsys):
    def interrupted() -> int:
        raise KeyboardInterrupt

    assert crash.run_main("companion", interrupted, []) == 130
    assert capsys.readouterr().err.strip() == "companion: interrupted"
    with pytest.raises(SystemExit) as e:
        crash.run_main("companion", lambda: sys.exit(3), [])
    assert e.value.code == 3


def test_the_message_is_folded_and_cut_to_one_line():
    s = crash.one_line(ValueError("x" * 1000 + "\nmore"))
    assert "\n" not in s and len(s) <= len("ValueError: ") + 300 and s.endswith("...")
    assert crash.one_line(ValueError()) == "ValueError"


def test_companion_config_error_stays_exit_2_with_one_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[trajectory]\nduration = -1\n")
    companion = Path(sys.executable).with_name("companion")
    p = subprocess.run([str(companion), "sitl", "--config", str(bad), "--out", str(tmp_path / "out")],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2, (p.returncode, p.stderr)
    assert "Traceback" not in p.stderr and p.stderr.strip().startswith("companion: config error:"), p.stderr
    assert not (tmp_path / "out" / "crash").exists()


@pytest.mark.parametrize("csv", ["missing.csv", "bad.csv"])
def test_companion_run_refuses_a_missing_or_bad_csv_file_before_anything_connects(tmp_path, csv):
    """issue #13 item 2: the trajectory's file is checked before the mocap probe and the link
    (it used to wait 2 s for mocap and print what is missing there, then the config error)."""
    (tmp_path / "bad.csv").write_text("t,x,y,z\n0,0,0,-1\n1,0,0,x\n")
    conf = tmp_path / "csv.toml"
    conf.write_text(f'[trajectory]\nkind = "csv"\ncsv_file = "{csv}"\n')
    companion = Path(sys.executable).with_name("companion")
    p = subprocess.run([str(companion), "run", "--config", str(conf)], capture_output=True, text=True, timeout=60,
                       cwd=tmp_path)
    assert p.returncode == 2, (p.returncode, p.stderr)
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("companion: config error: trajectory.csv_file"), p.stderr
    assert csv in lines[0] and "mocap" not in p.stderr


def test_an_exception_that_ends_a_thread_is_one_line_and_a_report_and_the_command_goes_on(tmp_path, capsys):
    import threading

    def command() -> int:
        th = threading.Thread(target=_deep_failure, name="receiver")
        th.start()
        th.join()
        return 0

    before = threading.excepthook
    assert crash.run_main("companion", command, ["status"], out_dir=tmp_path) == 0
    assert threading.excepthook is before  # restored
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("companion: internal error in thread receiver: KeyError: "), lines
    path = Path(lines[0].rpartition("(crash report: ")[2].rstrip(")"))
    assert path.parent == tmp_path / "crash" and "_deep_failure" in path.read_text()
