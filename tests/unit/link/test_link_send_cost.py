"""`companion.link.send_cost`: the benchmark's own bookkeeping (not its speed): every timed
send arrives and decodes, signed ones with a good signature, and the figures are ordered."""

from __future__ import annotations

import pytest

from companion.link.send_cost import main, measure


def test_that_every_timed_send_arrives_and_signed_ones_verify():
    rows = measure(300, batch=100)
    assert [(r.path, r.signed) for r in rows] == [("pymavlink", False), ("pymavlink", True)]
    for r in rows:
        assert (r.n, r.received, r.bad_signatures) == (300, 300, 0)
        assert 0.0 < r.pack_p50_us <= r.pack_p99_us
        assert r.pack_p50_us <= r.send_p50_us <= r.send_p99_us   # pack is part of the send


def test_that_a_bad_count_is_refused(capsys):
    with pytest.raises(SystemExit):
        main(["--n", "0"])
    assert "--n: expected >= 1, got 0" in capsys.readouterr().err
