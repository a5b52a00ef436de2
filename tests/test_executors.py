"""The executors on a trivial task: every executor returns the same outcomes, an error in one task is
reported without stopping the others, and bad sizes are refused."""

from __future__ import annotations

import os
import signal
import threading

import pytest

from simshear import executors as ex
from simshear.errors import ConfigError


def square_or_fail(x: int) -> dict:
    """A task: x^2 and the process it ran in; fails for x = 3."""
    if x == 3:
        raise ValueError("three is refused")
    return {"value": x * x, "pid": os.getpid()}


TASKS = [(f"t{x}", (x,)) for x in range(6)]


def _values(out):
    return {k: (o.status, o.value["value"] if o.value else o.message) for k, o in out.items()}


EXPECTED = {f"t{x}": ("ok", x * x) for x in range(6) if x != 3} | {"t3": ("error", "three is refused")}


def test_in_process_executor_runs_every_task_here():
    events = []
    out = ex.execute(square_or_fail, TASKS, ex.Local(1), lambda kind, key, _: events.append((kind, key)))
    assert _values(out) == EXPECTED
    assert {o.value["pid"] for o in out.values() if o.value} == {os.getpid()}
    assert [e for e in events if e[0] != "start"] == [
        ("done", "t0"),
        ("done", "t1"),
        ("done", "t2"),
        ("error", "t3"),
        ("done", "t4"),
        ("done", "t5"),
    ]


def test_worker_processes_give_the_same_outcomes_elsewhere():
    out = ex.execute(square_or_fail, TASKS, ex.Local(2))
    assert _values(out) == EXPECTED
    pids = {o.value["pid"] for o in out.values() if o.value}
    assert os.getpid() not in pids and 1 <= len(pids) <= 2


def test_dask_local_cluster_gives_the_same_outcomes():
    pytest.importorskip(
        "dask.distributed", reason="the dask extra is not installed (pip install 'simshear[dask]')"
    )
    out = ex.execute(square_or_fail, TASKS, ex.Dask("local", 2))
    assert _values(out) == EXPECTED


@pytest.mark.parametrize("jobs", [0, -1, 100_000])
def test_worker_count_is_bounded(jobs):
    with pytest.raises(ConfigError, match=f"-j {jobs}"):
        ex.execute(square_or_fail, TASKS, ex.Local(jobs))


def echo(x: int) -> int:
    return x


def test_workers_killed_while_they_report_lose_only_their_tasks():
    """Doubtful case (a sweep hung after SIGKILL of both its workers): tasks that return at once keep
    the workers reporting all the time, and every third start kills its worker, so that kills land
    while a worker writes. Each task ends ok or lost, the pool never hangs (with one queue shared by
    the workers, a worker killed inside its put left the queue's lock taken and nothing more arrived)."""
    kills = []

    def on_event(kind, key, detail):
        if kind == "start" and len(kills) < 6 and int(key) % 3 == 0:
            kills.append(detail)
            os.kill(detail, signal.SIGKILL)

    box = {}
    t = threading.Thread(
        target=lambda: box.update(
            out=ex.execute(echo, [(str(i), (i,)) for i in range(40)], ex.Local(2), on_event)
        ),
        daemon=True,
    )
    t.start()
    t.join(120)
    assert not t.is_alive(), "the pool hung after its workers were killed"
    out = box["out"]
    assert set(out) == {str(i) for i in range(40)}
    assert {o.status for o in out.values()} <= {"ok", "lost"}
    assert all(out[k].value == int(k) for k in out if out[k].status == "ok")
    assert 1 <= sum(o.status == "lost" for o in out.values()) <= len(kills)
