"""The distributed evaluator on a real Dask ``LocalCluster`` of worker processes (issue 16).

One cluster serves the module: 2 worker processes first, scaled to 3.  The same runs give
bitwise the same points on 2 and 3 workers, as in this process and as the serial (unblocked)
run; a worker killed mid-run is replaced and the result is unchanged; a run checkpointed on 2
workers resumes on 3 with its partition and ends exactly where the uninterrupted run ends;
ensembles map over the cluster with the serial results.
"""

from __future__ import annotations

import os
import signal

import numpy as np
import pytest

distributed = pytest.importorskip("distributed")

import sphcvt  # noqa: E402
from sphcvt.distributed import DistributedSphere, client_mapper, connect, dask_map  # noqa: E402
from sphcvt.errors import Interrupted  # noqa: E402
from sphcvt.optimize import StopRule, run  # noqa: E402

N = 400
BLOCKS = 4
STOP = StopRule(tol=1e-4, max_evals=36)


def _surface(client=None):
    # halos of two spacings: the blocks hold a part of the sphere, not all of it
    return DistributedSphere(1.0, client=client, blocks=BLOCKS, min_cells=0, initial_halo=2.0)


@pytest.fixture(scope="module")
def start():
    return sphcvt.uniform_random(N, np.random.default_rng(11))


@pytest.fixture(scope="module")
def reference(start):
    """The run in this process (blocks one after another)."""
    return run("plbfgs", start, None, surface=_surface(), stop=STOP)


@pytest.fixture(scope="module")
def client():
    with connect("local:2") as c:
        yield c


def _workers(client) -> int:
    return len(client.scheduler_info(n_workers=-1)["workers"])


def _kernel_threads():
    return sphcvt.get_num_threads()


def test_local_workers_run_one_kernel_thread_each(client):
    # the worker processes share the cores already (sphcvt's kernel threads per worker: 1);
    # this process keeps its own count and environment
    from conftest import THREADS_ENV

    from sphcvt import _threads

    assert set(client.run(_kernel_threads).values()) == {1}
    assert os.environ.get("SPHCVT_NUM_THREADS") == THREADS_ENV
    assert _threads._setting is None


def test_two_workers_same_bits_and_memory_per_worker(client, start, reference):
    assert _workers(client) == 2
    surf = _surface(client)
    res = run("plbfgs", start, None, surface=surf, stop=STOP)
    assert np.array_equal(res.points, reference.points)
    assert res.energy == reference.energy and res.iterations == reference.iterations
    serial = run("plbfgs", start, None, stop=STOP)  # one process, no blocks: the same bits
    assert np.array_equal(res.points, serial.points) and res.energy == serial.energy
    info = surf.info()
    assert info["backend"] == "dask" and info["workers"] == 2 and info["blocks"] == BLOCKS
    assert 0 < info["halo_fraction"] < BLOCKS - 1  # the blocks do not all hold everything
    assert info["bytes_sent"] > 0 and info["bytes_received"] > 0
    mem = surf.memory()
    assert len(set(mem["placement"])) == 2  # the blocks are spread over both workers
    workers = [k for k in mem["processes"] if k != "client"]
    assert len(workers) == 2 and all(mem["processes"][w]["peak_rss"] > 0 for w in workers)
    kept = sum(b["triangulation_bytes"] for b in mem["blocks"])
    assert kept > 0 and sum(b["local"] for b in mem["blocks"]) >= N
    surf.close()


def test_worker_killed_mid_run_same_result(client, start, reference):
    surf = _surface(client)
    pids = client.run(os.getpid)
    victim = sorted(pids)[0]
    killed = []

    def kill(iteration, evaluation):
        if iteration == 6 and not killed:
            os.kill(pids[victim], signal.SIGKILL)
            killed.append(victim)

    res = run("plbfgs", start, None, surface=surf, stop=STOP, callback=kill)
    assert killed and surf.info()["blocks_recreated"] >= 1
    assert np.array_equal(res.points, reference.points) and res.energy == reference.energy
    client.wait_for_workers(2, timeout=60)  # the nanny restarts the killed worker
    surf.close()


class _KillsItsWorker:
    """ρ = 1 + z²/2, which kills the worker process evaluating it once a flag file exists
    (the first process to take the flag dies in the middle of a block's evaluation)."""

    def __init__(self, flag: str, client_pid: int) -> None:
        self.flag, self.client_pid = flag, client_pid

    def __call__(self, x):
        if os.getpid() != self.client_pid:
            try:
                os.rename(self.flag, self.flag + ".taken")  # one process wins the flag
            except FileNotFoundError:
                pass
            else:
                os.kill(os.getpid(), signal.SIGKILL)
        return 1.0 + 0.5 * x[:, 2] ** 2


def test_worker_killed_during_a_block_evaluation_same_result(client, start, tmp_path):
    client.wait_for_workers(2, timeout=60)
    flag = str(tmp_path / "kill")
    rho = _KillsItsWorker(flag, os.getpid())
    stop = StopRule(tol=1e-4, max_evals=16)
    ref = run("plbfgs", start, rho, surface=_surface(), stop=stop)

    def arm(iteration, evaluation):
        if iteration == 3:
            open(flag, "w").close()

    surf = _surface(client)
    res = run("plbfgs", start, rho, surface=surf, stop=stop, callback=arm)
    assert os.path.exists(flag + ".taken")  # a worker took the flag and died mid-call
    assert surf.info()["blocks_recreated"] >= 1
    assert np.array_equal(res.points, ref.points) and res.energy == ref.energy
    client.wait_for_workers(2, timeout=60)
    surf.close()


def test_checkpoint_on_two_workers_resumes_on_three(client, start, reference, tmp_path):
    ck = tmp_path / "run.npz"

    def stop_at(iteration, evaluation):
        if iteration == 8:
            raise KeyboardInterrupt

    with pytest.raises(Interrupted):
        run("plbfgs", start, None, surface=_surface(client), stop=STOP, callback=stop_at,
            checkpoint=ck)
    saved = np.load(ck)
    assert "dask_block_ptr" in saved and len(saved["dask_block_ptr"]) == BLOCKS + 1
    client.cluster.scale(3)
    client.wait_for_workers(3, timeout=60)
    surf = DistributedSphere(1.0, client=client, min_cells=0)  # blocks from the checkpoint
    res = run("plbfgs", start, None, surface=surf, stop=STOP, checkpoint=ck, resume=True)
    assert surf.info()["workers"] == 3 and surf.info()["blocks"] == BLOCKS
    assert np.array_equal(res.points, reference.points) and res.energy == reference.energy
    surf.close()


def test_three_workers_same_bits(client, start):
    if _workers(client) < 3:
        client.cluster.scale(3)
        client.wait_for_workers(3, timeout=60)
    rng = np.random.default_rng(12)
    here, there = _surface().evaluator(None), _surface(client)
    ev = there.evaluator(None)
    z = start
    for _ in range(4):  # moving points: repairs, halo rebuilds
        a, b = here.evaluate(z), ev.evaluate(z)
        assert a.energy == b.energy and np.array_equal(a.gradient, b.gradient)
        assert np.array_equal(a.kite_mass, b.kite_mass)
        z = sphcvt.Sphere().project(z + 0.01 * rng.standard_normal(z.shape))
    assert there.info()["workers"] == 3 and len(set(there.memory()["placement"])) == 3
    there.close()


def _square(x):
    return x * x


def test_maps_keep_order_and_multistart_selection_is_serial(client):
    assert dask_map(client, _square, range(7)) == [x * x for x in range(7)]
    from sphcvt.interp.pointsets import select_ccvt

    serial, info = select_ccvt(3, 5, starts=3, samples=500)
    mapped, info2 = select_ccvt(3, 5, starts=3, samples=500, mapper=client_mapper(client))
    assert np.array_equal(serial, mapped) and info == info2


def _die(x):
    if x == 2:
        os._exit(1)   # the worker process dies with the task
    return x


def test_a_task_that_kills_its_worker_is_a_cluster_error_not_a_traceback():
    """dask_map turns the cluster's KilledWorker into sphcvt.errors.ClusterError (a
    ConnectionError: the command line reports it in one line) naming the task."""
    import dask

    from sphcvt.errors import ClusterError

    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        with connect("local:1") as c:
            # the task that died, or another one the dying worker held
            with pytest.raises(ClusterError, match=r"task [1-4] of 4 \(_die\) was lost") as info:
                dask_map(c, _die, range(4))
    assert isinstance(info.value, ConnectionError)
    assert isinstance(info.value.__cause__, distributed.KilledWorker)
