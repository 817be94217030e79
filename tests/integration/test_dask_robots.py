"""`swarmsplit run --dask`: the robot processes on the workers of a Dask cluster (a LocalCluster of worker
processes here), each worker given only its robots' credentials; the same run as with local robots."""

from __future__ import annotations

import json

import pytest

pytest.importorskip("dask.distributed")

from dask.distributed import LocalCluster

from swarmsplit.tools.experiment.launch import RunRequest, run
from swarmsplit.world.scenario import load_scenario

pytestmark = [pytest.mark.timeout(300), pytest.mark.xdist_group("dask_cluster")]  # one cluster for the module


@pytest.fixture(scope="module")
def cluster():
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None, host="127.0.0.1") as c:
        yield c


def test_robots_on_cluster_workers_make_the_same_run_as_local_robots(tmp_path, cluster):
    sc = load_scenario(None, {"run.robots": 4, "run.duration_s": 3.0})
    local = run(RunRequest(sc, "calibrated", tmp_path / "local", progress=False, record=False))
    remote = run(
        RunRequest(sc, "calibrated", tmp_path / "dask", progress=False, record=False, dask=cluster.scheduler_address)
    )
    assert local.exit_code == remote.exit_code == 0, remote.message
    agents = remote.summary.agents
    assert [a["id"] for a in agents] == [0, 1, 2, 3] and all(a["exit_code"] == 0 for a in agents)
    workers = {a["worker"] for a in agents}
    assert workers == set(cluster.scheduler_info["workers"])  # a block of robots on each worker
    assert {a["worker"] for a in agents[:2]} != {a["worker"] for a in agents[2:]}
    # the same run to the last bit, wherever the robots ran
    traj = {k: (tmp_path / k / "trajectory.npz").read_bytes() for k in ("local", "dask")}
    assert traj["local"] == traj["dask"]
    summary = json.loads((tmp_path / "dask" / "summary.json").read_text())
    assert summary["completed"] and summary["agents"][0]["worker"] in workers


def test_a_robot_that_does_not_join_is_named_with_its_worker(tmp_path, cluster, monkeypatch):
    # a controller this process can import and the workers' robots cannot: every robot exits before it joins
    (tmp_path / "only_here.py").write_text(
        "from tests.integration.plain_controller import StraightAhead, StraightConfig\n"
    )
    (tmp_path / "straight.toml").write_text('name = "straight"\nrpm = 30.0\n')
    monkeypatch.syspath_prepend(str(tmp_path))
    sc = load_scenario(None, {"run.robots": 2, "run.duration_s": 2.0, "lockstep.join_timeout_s": 8.0})
    r = run(
        RunRequest(
            sc,
            str(tmp_path / "straight.toml"),
            tmp_path / "bad",
            progress=False,
            record=False,
            controller="only_here:StraightAhead",
            dask=cluster.scheduler_address,
        )
    )
    assert r.exit_code != 0 and "did not join" in r.message, r.message
    assert "placed on worker tcp://127.0.0.1:" in r.message and "only_here" in r.message, r.message
