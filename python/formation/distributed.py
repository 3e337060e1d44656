"""A sweep fanned out over many machines with Dask: every grid point of `formation sweep` is one
Dask task, run on whichever worker is free, into one sweep folder every machine sees.

    python -m formation.distributed experiments/chain-scale.toml --scheduler tcp://10.0.0.1:8786 \\
        --out /shared/runs/chain-scale
    python -m formation.distributed paper-line --local 2 --out runs/sw -- --vary latency=0,20ms

or from Python:

    from distributed import Client
    import formation.distributed as fd
    fd.sweep("experiments/chain-scale.toml", client=Client("tcp://10.0.0.1:8786"),
             out="/shared/runs/chain-scale")

Each task is `python -m formation sweep SWEEP --out OUT --only I` on its worker (the same
`formation` package installed on every machine, the same paths): the run is written to
`OUT/runs/.partial/` and moved into `OUT/runs/` once complete, so a task whose worker dies is
simply run again elsewhere (Dask re-runs it; `retries` covers failures of its own), and a run
that finished is never run again: calling `sweep` again after a kill resumes. At the end
`formation sweep ... --collect` writes `OUT/sweep.csv`, `sweep.parquet` and the figures, the
same table a one-machine `formation sweep` writes. Batch clusters (Slurm, PBS) are reached
with `dask-jobqueue`'s clusters and the same client.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from collections.abc import Sequence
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


def run_point(sweep_arg: str, out: str, args: Sequence[str], index: int) -> dict[str, Any]:
    """One task: grid point `index` run into `out` on this machine (nothing if already done).
    Returns {"index", "returncode", "stderr"}; raises RuntimeError when the run failed, so Dask
    retries it."""
    r = subprocess.run(_formation("sweep", sweep_arg, "--out", out, "--only", str(index), "-q",
                                  *args),
                       capture_output=True, text=True, check=False)
    if r.returncode != 0:
        raise RuntimeError(f"grid point {index} failed (exit {r.returncode}): {r.stderr.strip()}")
    return {"index": index, "returncode": r.returncode, "stderr": r.stderr}


def collect(sweep_arg: str, out: str | os.PathLike, args: Sequence[str] = (),
            quiet: bool = True) -> int:
    """`formation sweep ... --collect`: writes the tables of the finished runs; its exit code
    (1 while runs are missing)."""
    words = ["sweep", _absolute(sweep_arg), "--out", os.fspath(out), "--collect", *args]
    if quiet:
        words.append("-q")
    return subprocess.run(_formation(*words), check=False).returncode


def sweep(sweep_arg: str, *, client: Any, out: str | os.PathLike,
          args: Sequence[str] = (), retries: int = 2) -> Path:
    """Runs every unfinished grid point of `sweep_arg` (an experiment file, or a scenario with
    `args` such as `["--vary", "latency=0,20ms"]`) as a Dask task on `client`'s cluster, then
    writes the tables; returns the sweep folder. `out` must be a folder every worker sees.
    Raises RuntimeError naming the points that failed after `retries` retries."""
    from distributed import as_completed

    out_s = str(Path(out).resolve())
    sweep_s = _absolute(sweep_arg)
    todo = [p["index"] for p in plan(sweep_s, out_s, args) if not p["done"]]
    futures = client.map(run_point, [sweep_s] * len(todo), [out_s] * len(todo),
                         [list(args)] * len(todo), todo, retries=retries, pure=False)
    failed = []
    for f in as_completed(futures):
        if f.status == "error":
            failed.append(str(f.exception()))
    collect(sweep_s, out_s, args)
    if failed:
        raise RuntimeError(f"{len(failed)} of {len(todo)} runs failed: " + "; ".join(failed))
    return Path(out_s)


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
        folder = sweep(a.sweep, client=client, out=a.out, args=a.args, retries=a.retries)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    print(folder / "sweep.csv")
    return 0


if __name__ == "__main__":
    sys.exit(main())
