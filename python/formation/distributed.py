"""A sweep fanned out over many machines with Dask: the grid points of `formation sweep` go out
as Dask tasks of a few points each, run on whichever worker is free; no file system is shared.

    python -m formation.distributed experiments/chain-scale.toml --scheduler tcp://10.0.0.1:8786 \
        --out runs/chain-scale
    python -m formation.distributed paper-line --local 2 --out runs/sw -- --vary latency=0,20ms

or from Python:

    from distributed import Client
    import formation.distributed as fd
    fd.sweep("experiments/chain-scale.toml", client=Client("tcp://10.0.0.1:8786"),
             out="runs/chain-scale")

Here (the client) `formation sweep SWEEP --out OUT --plan` resolves the experiment into
`OUT/experiment.toml` (self-contained: the scenario inline) and lists its runs. Each task gets
that text and some runs' indices, runs `python -m formation sweep experiment.toml --only I,J,..`
in a temporary folder of its worker (the `formation` package installed there; one process start
for the task, about 0.1 s, more than a short run) and returns the runs' folders as bytes; the client writes it to `OUT/runs/.partial/` and renames it into `OUT/runs/`,
so every run folder is complete or absent. A task whose worker dies is run again on another one
(Dask's own retry; `retries` covers failures of the run itself); a run already in `OUT/runs/`
with the same hash is never run again, so calling `sweep` again after a kill resumes. At the end
`formation sweep OUT/experiment.toml --out OUT --collect` writes `sweep.csv`, `sweep.parquet`
and the figures: the very table a one-machine `formation sweep` writes. Batch clusters (Slurm,
PBS) are reached with `dask-jobqueue`'s clusters and the same client (docs/sweeps.md).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any


def _formation(*words: str) -> list[str]:
    """The command line of `formation WORDS...` through this interpreter's package."""
    return [sys.executable, "-m", "formation", *words]


def _absolute(sweep_arg: str) -> str:
    """A file argument made absolute (workers may start elsewhere); a shipped name as it is."""
    p = Path(sweep_arg)
    return str(p.resolve()) if p.exists() else sweep_arg


def plan(sweep_arg: str, out: str | os.PathLike, args: Sequence[str] = ()) -> list[dict[str, Any]]:
    """The grid's runs (index, name, hash, done) as `formation sweep ... --plan` lists them;
    creates the sweep folder. Raises subprocess.CalledProcessError (its stderr says why) on
    bad input."""
    r = subprocess.run(_formation("sweep", _absolute(sweep_arg), "--out", os.fspath(out),
                                  "--plan", *args),
                       capture_output=True, text=True, check=False)
    if r.returncode != 0:
        raise subprocess.CalledProcessError(r.returncode, r.args, r.stdout, r.stderr)
    return [json.loads(line) for line in r.stdout.splitlines() if line.strip()]


def run_point(experiment: str, index: int) -> dict[str, Any]:
    """One task, on a worker: grid point `index` of the resolved experiment text `experiment`,
    run in a temporary folder. Returns {"index", "name", "files": {relative path: bytes}} of its
    run folder; raises RuntimeError when the run failed, so Dask retries it."""
    with tempfile.TemporaryDirectory(prefix="formation-task-") as d:
        exp = Path(d) / "experiment.toml"
        exp.write_text(experiment)
        out = Path(d) / "sweep"
        r = subprocess.run(_formation("sweep", str(exp), "--out", str(out), "--only", str(index),
                                      "-q"), capture_output=True, text=True, check=False)
        if r.returncode != 0:
            raise RuntimeError(f"grid point {index} failed (exit {r.returncode}): "
                               f"{r.stderr.strip()}")
        [folder] = [p for p in (out / "runs").iterdir() if p.is_dir() and p.name != ".partial"]
        files = {str(f.relative_to(folder)): f.read_bytes()
                 for f in sorted(folder.rglob("*")) if f.is_file()}
        return {"index": index, "name": folder.name, "files": files, "worker": _worker()}


def run_points(experiment: str, points: Sequence[tuple[int, str]]) -> list[dict[str, Any]]:
    """One task of several grid points, on a worker: the `(index, name)` pairs of `points` of
    the resolved experiment text `experiment`, run by one `formation sweep --only I,J,...` in a
    temporary folder (one process start for them all). Returns a result like `run_point`'s per
    point; raises RuntimeError when a run failed, so Dask retries the task."""
    with tempfile.TemporaryDirectory(prefix="formation-task-") as d:
        exp = Path(d) / "experiment.toml"
        exp.write_text(experiment)
        out = Path(d) / "sweep"
        only = ",".join(str(i) for i, _ in points)
        r = subprocess.run(_formation("sweep", str(exp), "--out", str(out), "--only", only, "-q"),
                           capture_output=True, text=True, check=False)
        if r.returncode != 0:
            raise RuntimeError(f"grid points {only} failed (exit {r.returncode}): "
                               f"{r.stderr.strip()}")
        worker = _worker()
        results = []
        for index, name in points:
            folder = out / "runs" / name
            files = {str(f.relative_to(folder)): f.read_bytes()
                     for f in sorted(folder.rglob("*")) if f.is_file()}
            results.append({"index": index, "name": name, "files": files, "worker": worker})
        return results


def _batch(todo: int, workers: int, batch: int | None) -> int:
    """Grid points a task: `batch`, or about four tasks a worker (one process start is about
    0.1 s, more than a short run), at most 64."""
    if batch is not None:
        return max(1, batch)
    return max(1, min(64, -(-todo // (4 * max(1, workers)))))


def _worker() -> str | None:
    """The address of the Dask worker running this task, if one is."""
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return None


def store(out: str | os.PathLike, result: dict[str, Any]) -> Path:
    """Writes a task's run folder into `out/runs/` whole: aside first, then renamed over any
    older folder of that name."""
    runs = Path(out) / "runs"
    partial = runs / ".partial" / result["name"]
    shutil.rmtree(partial, ignore_errors=True)
    for rel, data in result["files"].items():
        f = partial / rel
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_bytes(data)
    final = runs / result["name"]
    shutil.rmtree(final, ignore_errors=True)
    partial.rename(final)
    return final


def collect(sweep_arg: str | os.PathLike, out: str | os.PathLike, args: Sequence[str] = (),
            quiet: bool = True) -> int:
    """`formation sweep ... --collect`: writes the tables of the finished runs; its exit code
    (1 while runs are missing)."""
    words = ["sweep", _absolute(os.fspath(sweep_arg)), "--out", os.fspath(out), "--collect", *args]
    if quiet:
        words.append("-q")
    return subprocess.run(_formation(*words), check=False).returncode


def sweep(sweep_arg: str, *, client: Any, out: str | os.PathLike,
          args: Sequence[str] = (), retries: int = 2, progress: bool = False,
          on_stored: Callable[[dict[str, Any]], None] | None = None,
          batch: int | None = None) -> Path:
    """Runs every unfinished grid point of `sweep_arg` (an experiment file, or a scenario with
    `args` such as `["--vary", "latency=0,20ms"]`) as Dask tasks on `client`'s cluster, `batch`
    points a task (default: about four tasks a worker), writes each finished run into `out` as
    its task returns (then calls `on_stored` with the run's result: index, name, worker), then
    the tables; returns the sweep folder. Raises RuntimeError naming the points that failed
    after `retries` retries."""
    from distributed import as_completed

    out_p = Path(out).resolve()
    todo = [(p["index"], p["name"]) for p in plan(sweep_arg, out_p, args) if not p["done"]]
    experiment = (out_p / "experiment.toml").read_text()
    size = _batch(len(todo), len(client.scheduler_info().get("workers", {})), batch)
    chunks = [todo[i:i + size] for i in range(0, len(todo), size)]
    futures = client.map(run_points, [experiment] * len(chunks), chunks, retries=retries,
                         pure=False)
    points = {f.key: len(c) for f, c in zip(futures, chunks)}
    failed, lost, n = [], 0, 0
    for f in as_completed(futures):
        if f.status == "error":
            failed.append(str(f.exception()))
            lost += points[f.key]
            continue
        for result in f.result():
            store(out_p, result)
            if on_stored is not None:
                on_stored({k: v for k, v in result.items() if k != "files"})
            n += 1
        if progress:
            print(f"{n}/{len(todo)} runs", file=sys.stderr, flush=True)
    collect(out_p / "experiment.toml", out_p)
    if failed:
        raise RuntimeError(f"{lost} of {len(todo)} runs failed: " + "; ".join(failed))
    return out_p


def main(argv: Sequence[str] | None = None) -> int:
    """`python -m formation.distributed SWEEP (--scheduler URL | --local N) --out DIR [-- ARGS]`."""
    ap = argparse.ArgumentParser(prog="python -m formation.distributed",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("sweep", help="an experiment file, or a scenario (with sweep options after --)")
    where = ap.add_mutually_exclusive_group(required=True)
    where.add_argument("--scheduler", help="the Dask scheduler's address, e.g. tcp://host:8786")
    where.add_argument("--local", type=int, metavar="N",
                       help="start a local cluster of N single-threaded worker processes")
    ap.add_argument("--out", required=True, help="the sweep folder (seen by every worker)")
    ap.add_argument("--retries", type=int, default=2)
    ap.add_argument("--batch", type=int, metavar="K",
                    help="grid points a task (default: about four tasks a worker, at most 64)")
    ap.add_argument("args", nargs="*", help="more `formation sweep` options (after --)")
    a = ap.parse_args(argv)
    from distributed import Client, LocalCluster

    if a.local:
        cluster = LocalCluster(n_workers=a.local, threads_per_worker=1, processes=True,
                               dashboard_address=None)
        client = Client(cluster)
    else:
        cluster, client = None, Client(a.scheduler)
    try:
        folder = sweep(a.sweep, client=client, out=a.out, args=a.args, retries=a.retries,
                       progress=True, batch=a.batch)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    print(folder / "sweep.csv")
    return 0


if __name__ == "__main__":
    sys.exit(main())
