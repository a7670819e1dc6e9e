"""A simulated study on a dask.distributed cluster (two worker processes on 127.0.0.1, one
of them killed while it works) records the numbers of the same study run in one process,
down to the bytes of the measures."""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path

import pytest

from study.design import load_design
from study.simulated_studies import simulate_study

distributed = pytest.importorskip("distributed", reason="the [dask] extra is not installed")

from test_study_simulate import _numbers, _short_protocol  # noqa: E402


def _metrics(sessions: Path, out: Path) -> bytes:
    from phri import main

    assert main(["analyze", str(sessions), "--out", str(out)]) == 0
    return (out / "metrics.csv").read_bytes()


async def _exit_now() -> None:
    os._exit(1)  # the worker process dies mid-trial, as a machine that is switched off


def _kill_a_busy_worker(client, done: threading.Event, killed: list[str]) -> None:
    """Once a worker is running a trial, end its process (its nanny starts a new one)."""
    deadline = time.monotonic() + 120
    while not done.is_set() and time.monotonic() < deadline:
        busy = [address for address, keys in client.processing().items()
                if any(str(key).startswith("phri-trial-") for key in keys)]
        if busy:
            client.run(_exit_now, workers=busy[:1], wait=False)
            killed.append(busy[0])
            return
        time.sleep(0.05)


@pytest.mark.slow  # about 35 s on a 2.0 GHz 2-core machine
def test_a_cluster_study_records_what_a_local_one_records(tmp_path):
    design = load_design(_short_protocol(tmp_path))
    local = simulate_study(design, participants=2, out=tmp_path / "local", seed=3, jobs=1,
                           progress=False, max_attempts=20)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        done, killed = threading.Event(), []
        killer = threading.Thread(target=_kill_a_busy_worker, args=(client, done, killed))
        killer.start()
        try:
            remote = simulate_study(design, participants=2, out=tmp_path / "cluster", seed=3,
                                    progress=False, max_attempts=20, scheduler=client)
        finally:
            done.set()
            killer.join()
        seen = [key for key in client.run_on_scheduler(
            lambda dask_scheduler: list(dask_scheduler.task_prefixes))]
    assert killed, "no worker was running a trial to kill"
    assert any("phri-trial" in key for key in seen)
    numbers_local, numbers_remote = _numbers(local), _numbers(remote)
    assert len([k for k in numbers_local if k.endswith(".mcap")]) >= 8
    assert numbers_remote == numbers_local
    assert _metrics(remote, tmp_path / "m-cluster") == _metrics(local, tmp_path / "m-local")


def test_run_tasks_gives_the_results_in_order_everywhere():
    import operator

    from study.cluster import executor, run_tasks

    arguments = [(i, i + 1) for i in range(6)]
    expected = [i * (i + 1) for i in range(6)]
    assert run_tasks(operator.mul, arguments, progress=False) == expected
    assert run_tasks(operator.mul, arguments, jobs=2, progress=False) == expected
    with executor(jobs=1) as none:
        assert none is None
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        assert run_tasks(operator.mul, arguments, scheduler=cluster.scheduler_address,
                         progress=False) == expected
        with executor(scheduler=cluster.scheduler_address) as pool:  # what phri power uses
            assert [pool.submit(operator.mul, *a).result() for a in arguments] == expected
