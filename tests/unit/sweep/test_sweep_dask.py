"""`companion sweep --dask` (issue #12 item 2): the same cases through the console entry point on a
real `dask.distributed.LocalCluster` (2 worker processes on loopback) equal the local pool's,
case by case; a raising and a hanging case are recorded with their error while the others
finish."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from slungload_core.config import load_config
from slungload_tools.sim import run_sim
from slungload_tools.sweep.spec import load_spec
from tests.unit.sweep.test_sweep import failing_spec

distributed = pytest.importorskip("distributed")

REPO = Path(__file__).resolve().parents[3]
NOT_COMPARED = {"wall_s", "cpu_s", "realtime_factor"}  # the machine's, not the flight's


def companion(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "companion.cli", *args], cwd=REPO, capture_output=True,
                          text=True, timeout=timeout)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    work = tmp_path_factory.mktemp("dask-workers")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None, local_directory=str(work)) as c:
        yield c


def rows(out: Path) -> dict[str, dict]:
    return {r["case_id"]: r for r in pq.read_table(out / "results.parquet").to_pylist()}


def same(a: float | str, b: float | str) -> bool:
    return a == b or (isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b))


@pytest.mark.slow
def test_that_the_dask_cluster_flies_the_same_cases_as_the_local_pool(tmp_path, cluster):
    spec = tmp_path / "tiny.toml"
    spec.write_text("""
seeds = [1]
[base]
profile = "ideal"
trajectory = "hover"
duration = 8.0
config = ["base.toml"]
[axes."load.mass"]
grid = [0.03, 0.05]
""")
    (tmp_path / "base.toml").write_text("[cable]\nlength = 0.55\n")  # a base overlay only this folder has
    local = companion("sweep", str(spec), "--out", str(tmp_path / "local"), "--workers", "2", "--json")
    assert local.returncode == 0, local.stderr
    dask = companion("sweep", str(spec), "--out", str(tmp_path / "dask"), "--dask", cluster.scheduler_address,
                     "--json")
    assert dask.returncode == 0, dask.stderr
    a, b = rows(tmp_path / "local"), rows(tmp_path / "dask")
    assert sorted(a) == sorted(b) == ["c00000", "c00001"]
    for cid in a:
        assert a[cid]["exit"] == b[cid]["exit"] == "completed"
        assert (a[cid]["load.mass"], a[cid]["seed"]) == (b[cid]["load.mass"], b[cid]["seed"])
        differ = {k for k in a[cid] if k not in NOT_COMPARED and not same(a[cid][k], b[cid][k])}
        assert not differ, (cid, {k: (a[cid][k], b[cid][k]) for k in differ})
        assert 0 < a[cid]["load_rmse_m"] < 1.0
    assert a["c00000"]["load_rmse_m"] != a["c00001"]["load_rmse_m"]  # two masses fly differently
    # the base overlay (only in tmp_path) reached the workers: without its 0.55 m cable c00000 flies otherwise
    sp = load_spec(spec)
    case = tmp_path / "dask" / "cases" / "c00000.toml"
    assert run_sim(load_config([*sp.base_paths()[:-1], case], sp.overrides()), profile="ideal").metrics[
        "load_rmse_m"] != b["c00000"]["load_rmse_m"]


@pytest.mark.slow
def test_that_a_raising_and_a_hanging_case_on_dask_are_recorded_while_the_others_finish(tmp_path, cluster):
    spec = failing_spec(tmp_path, 2.0, hang_s=600.0)  # a raising, a hanging and a completing case
    out = tmp_path / "out"
    r = companion("sweep", str(spec), "--out", str(out), "--dask", cluster.scheduler_address, "--json")
    assert r.returncode == 1, r.stderr
    got = {(x["trajectory.kind"], x["trajectory.duration"]): x for x in rows(out).values()}
    assert got[("hover", 8.0)]["exit"] == "completed" and got[("hover", 8.0)]["load_rmse_m"] < 1.0
    hang = got[("hover", 600.0)]
    assert hang["exit"] == "timeout" and 2.0 <= hang["wall_s"] < 7.0 and math.isnan(hang["load_rmse_m"])
    assert "deadline" in hang["error"]
    for d in (8.0, 600.0):
        row = got[("csv", d)]
        assert row["exit"].startswith("error: ConfigError: trajectory.csv_file: cannot read"), row["exit"]
        assert row["error"] == row["exit"]


def test_that_without_dask_the_sweep_says_which_extra_to_install_before_writing_anything(tmp_path):
    spec = tmp_path / "s.toml"
    spec.write_text('[base]\nprofile = "ideal"\nduration = 8.0\n[axes."load.mass"]\ngrid = [0.03]\n')
    out = tmp_path / "out"
    code = ("import sys; sys.modules['distributed'] = None; from companion.cli import main; "  # import fails as if absent
            f"sys.argv = ['companion', 'sweep', {str(spec)!r}, '--out', {str(out)!r}, '--dask', 'tcp://127.0.0.1:9']; "
            "sys.exit(main())")
    r = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr  # one line
    assert "slungload-companion[cluster]" in r.stderr and not out.exists()
