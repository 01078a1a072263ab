"""`sim-bridge` CLI: `run` explains it arrives with issue #3 and exits with 2."""

from __future__ import annotations

import pytest

from sim_bridge.cli import main


def test_that_run_explains_it_arrives_with_issue_3_and_returns_2(capsys):
    assert main(["run"]) == 2
    err = capsys.readouterr().err
    assert "issue #3" in err and "sim-bridge run" in err


def test_that_no_subcommand_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as exc:
        main([])
    assert exc.value.code == 2
    assert "usage: sim-bridge" in capsys.readouterr().err


def test_that_help_lists_run(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    assert "run" in capsys.readouterr().out
