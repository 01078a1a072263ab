"""The soak's reader of the bridge's growing truth CSV (slungload_tools.soak.TruthTail): each
read returns only the complete rows written since the last one, the same numbers by numpy's
parser as field by field, and a ragged row (a bridge killed mid-line) still reads."""

from __future__ import annotations

import json

import numpy as np

from slungload_tools.soak import TruthTail

COLUMNS = ["t", "p_Q_n", "armed", "mode", "f_ext_n"]


def _row(i: int) -> str:
    return f"{i * 0.01:g},{-0.05 + 1e-3 * i:.6g},{i % 2},{'OFFBOARD' if i % 3 else 'AUTO.LOITER'},{i * 1e-4:g}"


def test_reads_only_new_complete_rows_with_the_values_written(tmp_path):
    path = tmp_path / "truth0.csv"
    meta = {"vehicle": 0, "cable_length": 0.5}
    path.write_text("# " + json.dumps(meta) + "\n" + ",".join(COLUMNS) + "\n"
                    + "".join(_row(i) + "\n" for i in range(50)) + _row(50)[:7], encoding="utf-8")
    tail = TruthTail(path)
    first = tail.read_new()
    assert tail.meta == meta and tail.columns == COLUMNS
    assert first is not None and len(first["t"]) == 50  # the half-written row 50 waits
    assert np.allclose(first["p_Q_n"], [-0.05 + 1e-3 * i for i in range(50)], atol=1e-9)
    assert list(first["mode"][:3]) == ["AUTO.LOITER", "OFFBOARD", "OFFBOARD"]
    with path.open("a", encoding="utf-8") as f:
        f.write(_row(50)[7:] + "\n" + "".join(_row(i) + "\n" for i in range(51, 80)))
    second = tail.read_new()
    assert second is not None and np.allclose(second["t"], [i * 0.01 for i in range(50, 80)])
    assert tail.read_new() is None  # nothing new
    data = path.read_bytes()
    body = data[data.index(b"\n", data.index(b"\n") + 1) + 1:]
    slow = tail._parse_rows(body.rstrip(b"\n"))
    for name in COLUMNS:
        both = np.concatenate([first[name], second[name]])
        assert np.array_equal(both, slow[name]), name


def test_a_ragged_row_reads_field_by_field(tmp_path):
    path = tmp_path / "truth0.csv"
    path.write_text(",".join(COLUMNS) + "\n" + _row(0) + "\n" + "0.01,-0.05\n", encoding="utf-8")
    out = TruthTail(path).read_new()
    assert out is not None and len(out["t"]) == 2
    assert np.isnan(out["f_ext_n"][1]) and out["p_Q_n"][1] == -0.05
