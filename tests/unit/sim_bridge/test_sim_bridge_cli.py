"""`sim-bridge` argument checks that must fail before anything starts (no sockets opened)."""

from __future__ import annotations

import pytest

from sim_bridge.cli import main


@pytest.mark.parametrize("args,match", [
    (["--fault", "blackout@3"], "expected one of"),
    (["--fault", "thrust_loss=2@3"], "fraction"),
    (["--signing-key", "abcd"], "64 hex digits"),
    (["--zenoh-listen", "tcp/10.0.0.1:7447"], "loopback endpoints only"),
    (["--profile", "nosuch"], "unknown profile"),
])
def test_that_bad_run_arguments_are_refused_with_a_message(capsys, args, match):
    assert main(["run", *args]) == 2
    assert match in capsys.readouterr().err


def test_that_run_without_a_subcommand_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as e:
        main([])
    assert e.value.code == 2
