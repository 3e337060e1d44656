"""Sweeps fanned out over Dask (`formation.distributed`): the table equals the one-machine
sweep's byte for byte; a sweep resumes without running a finished run again; with a scheduler and
two workers as separate processes, one in a network namespace with its own /tmp and /dev/shm, a
worker killed mid-sweep still gives the complete table."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

distributed = pytest.importorskip("distributed")

import formation.distributed as fd  # noqa: E402

SWEEP = ["--vary", "latency=0,20ms", "--seeds", "2", "--duration", "0.5", "--in-process"]
BIN = Path(sys.executable).parent


def one_machine(tmp_path: Path, args: list[str]) -> bytes:
    """sweep.csv of the same sweep by `formation sweep` on this machine."""
    one = tmp_path / "one"
    subprocess.run([sys.executable, "-m", "formation", "sweep", "paper-line", "--out", str(one),
                    "-q", *args], check=True)
    return (one / "sweep.csv").read_bytes()


def test_a_dask_sweep_equals_the_one_machine_sweep_and_resumes(tmp_path: Path):
    fanned = tmp_path / "fanned"
    fd.plan("paper-line", fanned, SWEEP)
    # A sweep killed after one run: that run is finished in the folder.
    fd.store(fanned, fd.run_point((fanned / "experiment.toml").read_text(), 1))
    [first] = [p for p in fd.plan("paper-line", fanned, SWEEP) if p["done"]]
    assert first["index"] == 1
    kept = fanned / "runs" / first["name"] / "summary.json"
    before = kept.stat().st_mtime_ns
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        fd.sweep("paper-line", client=client, out=fanned, args=SWEEP)
    assert all(p["done"] for p in fd.plan("paper-line", fanned, SWEEP))
    assert kept.stat().st_mtime_ns == before, "a finished run was run again"
    assert (fanned / "sweep.csv").read_bytes() == one_machine(tmp_path, SWEEP)


def test_collect_says_what_is_missing(tmp_path: Path):
    out = tmp_path / "part"
    fd.plan("paper-line", out, SWEEP)
    fd.store(out, fd.run_point((out / "experiment.toml").read_text(), 0))
    assert fd.collect("paper-line", out, SWEEP) == 1
    assert (out / "sweep.csv").read_text().count("\n") > 1


def ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True)


@pytest.fixture
def netns():
    """A network namespace reached over a veth pair: (name, host address, its address);
    removed afterwards, even on failure."""
    if os.geteuid() != 0 or not shutil.which("ip") or not shutil.which("unshare"):
        pytest.skip("needs root, iproute2's ip and unshare (as .ci/run has)")
    tag = uuid.uuid4().hex[:6]
    name, host_if, ns_if = f"fmdask{tag}", f"fmh{tag}", f"fmn{tag}"
    net = f"10.213.{int(tag[:2], 16)}"
    try:
        ip("netns", "add", name)
        ip("link", "add", host_if, "type", "veth", "peer", "name", ns_if)
        ip("link", "set", ns_if, "netns", name)
        ip("addr", "add", f"{net}.1/24", "dev", host_if)
        ip("link", "set", host_if, "up")
        ip("-n", name, "addr", "add", f"{net}.2/24", "dev", ns_if)
        ip("-n", name, "link", "set", ns_if, "up")
        ip("-n", name, "link", "set", "lo", "up")
        yield name, f"{net}.1", f"{net}.2"
    finally:
        subprocess.run(["ip", "netns", "del", name], capture_output=True)
        subprocess.run(["ip", "link", "del", host_if], capture_output=True)


def start(cmd: list[str], log: Path) -> subprocess.Popen:
    """A process in a session of its own (so its whole group can be killed), its output in
    `log`."""
    with open(log, "w") as f:
        return subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT, start_new_session=True)


def stop(p: subprocess.Popen) -> None:
    """Kills `p`'s whole process group and reaps it."""
    if p.poll() is None:
        try:
            os.killpg(p.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    p.wait(timeout=30)


def test_workers_apart_and_one_killed_mid_sweep_still_give_the_whole_table(tmp_path, netns):
    name, host, inside = netns
    port = 20000 + int(uuid.uuid4().hex[:3], 16)
    address = f"tcp://{host}:{port}"
    args = ["--vary", "latency=0,10,20,30ms", "--seeds", "2", "--duration", "1", "--in-process"]
    dask = str(BIN / "dask")
    # The second worker has a network, a /tmp and a /dev/shm of its own: nothing is shared with
    # the client but what travels over the veth pair.
    private = ["ip", "netns", "exec", name, "unshare", "--mount", "--propagation", "private",
               "sh", "-c", "mount -t tmpfs none /tmp && mount -t tmpfs none /dev/shm && cd / && "
               "exec \"$@\"", "sh"]
    logs = [tmp_path / f"{n}.log" for n in ("scheduler", "here", "apart")]
    procs = [start([dask, "scheduler", "--host", host, "--port", str(port), "--no-dashboard"],
                   logs[0])]
    try:
        procs.append(start([dask, "worker", address, "--nthreads", "1", "--no-dashboard",
                            "--name", "here"], logs[1]))
        procs.append(start(private + [dask, "worker", address, "--nthreads", "1",
                                      "--no-dashboard", "--host", inside, "--name", "apart"],
                           logs[2]))
        seen: list[dict] = []

        def kill_the_first_worker(result: dict) -> None:
            seen.append(result)
            if len(seen) == 1:
                stop(procs[1])

        with distributed.Client(address, timeout=60) as client:
            try:
                client.wait_for_workers(2, timeout=90)
            except distributed.TimeoutError:
                pytest.fail("workers missing:\n" + "\n".join(
                    f"{p.name}: {p.read_text()[-1500:]}" for p in logs))
            out = tmp_path / "fanned"
            fd.sweep("paper-line", client=client, out=out, args=args,
                     on_stored=kill_the_first_worker)
        assert len(seen) == 8 and procs[1].poll() is not None
        assert any(r["worker"] and inside in r["worker"] for r in seen), seen
        assert (out / "sweep.csv").read_bytes() == one_machine(tmp_path, args)
    finally:
        for p in reversed(procs):
            stop(p)


def test_a_task_of_several_points_returns_each_run_folder_whole(tmp_path: Path):
    out = tmp_path / "batched"
    points = [(p["index"], p["name"]) for p in fd.plan("paper-line", out, SWEEP)]
    results = fd.run_points((out / "experiment.toml").read_text(), points[1:4])
    assert [r["index"] for r in results] == [1, 2, 3]
    for r in results:
        assert {"log.bin", "summary.json", "scenario.toml"} <= set(r["files"]), r["name"]
        fd.store(out, r)
    done = [p["index"] for p in fd.plan("paper-line", out, SWEEP) if p["done"]]
    assert done == [1, 2, 3]


def test_tasks_hold_about_four_a_worker_or_the_batch_asked_for():
    assert fd._batch(120, 2, None) == 15
    assert fd._batch(3, 8, None) == 1
    assert fd._batch(100_000, 2, None) == 64
    assert fd._batch(120, 2, 7) == 7
    assert fd._batch(120, 0, None) == 30
