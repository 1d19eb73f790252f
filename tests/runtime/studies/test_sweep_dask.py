"""Sweeps on a real Dask cluster: a ``dask scheduler`` and two ``dask worker`` processes on
loopback, started and stopped here. The 12-point sweep (3 loss values x 2 thresholds x 2
seeds) equals the local one point by point, runs nothing the second time, keeps every point
exactly once when a worker is killed mid-sweep, and a lost scheduler is a clear error with a
folder the next run continues."""

from __future__ import annotations

import json
import threading

import pandas as pd
import pytest

from tests.conftest import PAPER
from tests.runtime.studies.dask_cluster import LoopbackCluster
from zenform.agents.contract import PAPER_LAW
from zenform.runtime.studies import store
from zenform.runtime.studies.cluster import ClusterError
from zenform.runtime.studies.point import PointTask, process_code, run_task
from zenform.runtime.studies.sweep import FAILED, METRIC_COLUMNS, Grid, run_sweep

distributed = pytest.importorskip("distributed")

#: 0.2 s of simulated time: a point is a fraction of a second, the sweep a few seconds
GRID = Grid(str(PAPER), ("time.duration=0.2",), ("faults.loss=0,0.1,0.2", "trigger.eps_x=0.01,0.05"), 2)
#: what may differ between two runs of one point: how long it took, and the code hashes (a
#: tree edited between the local and the Dask sweep; each sweep checks its own workers' code)
TIMING = ("wall_s", "code_hash", "law_hash")


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    loop = LoopbackCluster(tmp_path_factory.mktemp("dask"))
    try:
        loop.start_scheduler()
        loop.add_worker()
        loop.add_worker()
        with distributed.Client(loop.address, timeout=30) as client:
            loop.wait_workers(client, 2)
            yield loop, client
    finally:
        loop.stop()


@pytest.fixture(scope="module")
def local_rows(tmp_path_factory):
    return run_sweep(GRID, out=tmp_path_factory.mktemp("local") / "sw", workers=2)


def prime(client) -> None:
    """Take the code hashes of this process and of every worker now, within a second of each
    other: the tree under test may be edited while the tests run (several sessions share it),
    and a worker compares the hash of the code it imported with the submitter's."""
    process_code.cache_clear()
    process_code(PAPER_LAW)
    client.run(_prime_worker)


def _prime_worker() -> None:
    process_code.cache_clear()
    process_code(PAPER_LAW)


def read_json(path):
    return json.loads(path.read_text())


def without(row: dict, keys=TIMING) -> dict:
    return {k: v for k, v in row.items() if k not in keys}


def test_a_sweep_on_scheduler_and_two_workers_equals_the_local_sweep(cluster, local_rows, tmp_path):
    _, client = cluster
    prime(client)
    rows = run_sweep(GRID, out=tmp_path / "sw", cluster=client)
    assert len(rows) == 12 and FAILED not in {r["status"] for r in rows}, [r["error"] for r in rows]
    assert [without(r) for r in rows] == [without(r) for r in local_rows]     # bit-identical metrics
    table = pd.read_parquet(tmp_path / "sw" / store.TABLE)
    assert len(table) == 12 and table["key"].is_unique and table["code_hash"].nunique() == 1
    assert set(table["faults.loss"]) == {"0", "0.1", "0.2"} and set(table["seed"]) == {0, 1}
    # run again: nothing new runs (the progress line never counts a point of this run)
    seen = []
    again = run_sweep(GRID, out=tmp_path / "sw", cluster=client, progress=seen.append)
    assert again == rows and seen == []


def test_a_worker_killed_mid_sweep_leaves_every_point_once(cluster, local_rows, tmp_path):
    loop, client = cluster
    victim = loop.add_worker()
    name = f"w{len(loop.workers) - 1}"       # its ``--name``
    loop.wait_workers(client, 3)
    prime(client)
    killed = threading.Event()

    def kill_when_busy(p):
        """SIGKILL the victim while it holds a point (the progress comes at least every second)."""
        if killed.is_set():
            return
        held = client.processing()
        mine = [a for a, w in client.scheduler_info()["workers"].items() if w.get("name") == name]
        if any(held.get(a) for a in mine):
            killed.set()
            loop.kill(victim)

    rows = run_sweep(GRID, out=tmp_path / "sw", cluster=client, progress=kill_when_busy)
    assert killed.is_set()
    assert [without(r) for r in rows] == [without(r) for r in local_rows]
    table = pd.read_parquet(tmp_path / "sw" / store.TABLE)
    assert len(table) == 12 and table["key"].is_unique


def test_an_interrupted_sweep_continues_with_the_missing_points(cluster, local_rows, tmp_path):
    _, client = cluster
    prime(client)
    out = tmp_path / "sw"

    def stop_after_five(p):
        if p.done >= 5:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(GRID, out=out, cluster=client, progress=stop_after_five)
    held = set(store.read_rows(out))
    assert 5 <= len(held) < 12 and not (out / "sweep.csv").exists()
    seen = []
    rows = run_sweep(GRID, out=out, cluster=client, progress=seen.append)
    assert seen[0].before == len(held) and seen[-1].done == 12
    assert [without(r) for r in rows] == [without(r) for r in local_rows]


def test_a_lost_scheduler_is_a_clear_error_and_the_folder_resumes(cluster, local_rows, tmp_path, monkeypatch):
    from zenform.runtime.studies import cluster as dask_side

    monkeypatch.setattr(dask_side, "LOST_S", 2.0)      # a test need not wait the default 15 s
    doomed = LoopbackCluster(tmp_path / "doomed")
    doomed.folder.mkdir()
    out = tmp_path / "sw"
    try:
        doomed.start_scheduler()
        doomed.add_worker()
        with distributed.Client(doomed.address, timeout=30) as client:
            doomed.wait_workers(client, 1)
            prime(client)

            def lose_scheduler(p):
                if p.done >= 3 and doomed.scheduler.poll() is None:
                    doomed.kill(doomed.scheduler)

            with pytest.raises(ClusterError, match="lost the Dask scheduler"):
                run_sweep(GRID, out=out, cluster=client, progress=lose_scheduler)
    finally:
        doomed.stop()
    assert 3 <= len(store.read_rows(out)) < 12
    prime(cluster[1])
    rows = run_sweep(GRID, out=out, cluster=cluster[1])
    assert [without(r) for r in rows] == [without(r) for r in local_rows]


@pytest.mark.zenoh
def test_distributed_points_run_on_the_workers_and_equal_their_sim_points(cluster, tmp_path):
    _, client = cluster
    prime(client)
    small = Grid(str(PAPER), ("time.duration=0.1",), ("trigger.eps_x=0.02,0.05",), 1)
    real = run_sweep(small, out=tmp_path / "real", cluster=client, distributed=True)
    sim = run_sweep(small, out=tmp_path / "sim", workers=1)
    assert [r["status"] for r in real] == [r["status"] for r in sim] and FAILED not in {r["status"] for r in real}
    # the clock plane's rate is measured in a real run and modelled in a sim one (traffic_model)
    same = [m for m in METRIC_COLUMNS if m != "clock_messages_per_second"]
    assert [[r[m] for m in same] for r in real] == [[r[m] for m in same] for r in sim]
    assert read_json(tmp_path / "real" / "sweep.json")["engine"] == "distributed"


def test_an_unreachable_scheduler_is_one_line_and_exit_4(tmp_path, monkeypatch):
    import socket

    from typer.testing import CliRunner

    from zenform.cli.main import app
    from zenform.runtime.studies import cluster as dask_side

    monkeypatch.setattr(dask_side, "CONNECT_S", 2.0)
    with socket.socket() as s:                        # a free port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    r = CliRunner().invoke(app, ["sweep", str(PAPER), "--set", "time.duration=0.05", "--vary", "trigger.eps_x=0.01",
                                 "--cluster", f"tcp://127.0.0.1:{port}", "--out", str(tmp_path / "sw")])
    assert r.exit_code == 4, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("zenform: ClusterError: cannot reach the Dask scheduler at tcp://127.0.0.1")


def test_a_worker_running_other_code_refuses_the_point(cluster):
    _, client = cluster
    prime(client)
    theirs = process_code(PAPER_LAW).as_dict() | {"zenform": "0" * 64}     # a submitter of another zenform
    task = PointTask("k", str(PAPER), ("time.duration=0.05",), {"values": {}, "seed": 0}, 0.01, code=theirs)
    row = client.submit(run_task, task, pure=False).result(timeout=120)
    assert row["status"] == FAILED and "is not the one on the submitter" in row["error"]
    assert row["code_hash"] == process_code(PAPER_LAW).zenform and row["triggers_total"] is None


def test_the_cli_runs_a_sweep_on_an_embedded_local_cluster(tmp_path, local_rows):
    from typer.testing import CliRunner

    from zenform.cli.main import app

    out = tmp_path / "sw"
    args = ["sweep", str(PAPER), "--set", "time.duration=0.2", "--vary", "faults.loss=0,0.1",
            "--vary", "trigger.eps_x=0.01", "--cluster", "local", "--out", str(out)]
    r = CliRunner().invoke(app, args)
    assert r.exit_code == 0, r.output
    assert "sweep: 2/2 done, 0 running, 0 failed" in r.stderr and "points/min" in r.stderr
    table = pd.read_parquet(out / store.TABLE)
    by_key = {row["key"]: row for row in local_rows}
    for row in table.to_dict("records"):                  # the same points as the local grid's
        assert row["triggers_total"] == by_key[row["key"]]["triggers_total"]
    again = CliRunner().invoke(app, args)                   # nothing left to run: no cluster started
    assert again.exit_code == 0 and "done" not in again.stderr
