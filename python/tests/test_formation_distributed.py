"""A sweep fanned out over a Dask cluster (two worker processes here) writes the same table as
the same sweep on one machine, and resumes: a run finished before is not run again."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

distributed = pytest.importorskip("distributed")

import formation.distributed as fd  # noqa: E402

SWEEP = ["--vary", "latency=0,20ms", "--seeds", "2", "--duration", "0.5", "--in-process"]


def test_a_dask_sweep_equals_the_one_machine_sweep_and_resumes(tmp_path: Path):
    one = tmp_path / "one"
    subprocess.run([sys.executable, "-m", "formation", "sweep", "paper-line", "--out", str(one),
                    "-q", *SWEEP], check=True)
    fanned = tmp_path / "fanned"
    # A sweep killed after one run: that run is finished in the folder.
    assert fd.run_point("paper-line", str(fanned.resolve()), SWEEP, 1)["returncode"] == 0
    [first] = [p for p in fd.plan("paper-line", fanned, SWEEP) if p["done"]]
    kept = fanned / "runs" / first["name"] / "summary.json"
    before = kept.stat().st_mtime_ns
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        fd.sweep("paper-line", client=client, out=fanned, args=SWEEP)
    assert all(p["done"] for p in fd.plan("paper-line", fanned, SWEEP))
    assert kept.stat().st_mtime_ns == before, "a finished run was run again"
    assert (fanned / "sweep.csv").read_bytes() == (one / "sweep.csv").read_bytes()


def test_collect_says_what_is_missing(tmp_path: Path):
    out = tmp_path / "part"
    fd.run_point("paper-line", str(out.resolve()), SWEEP, 0)
    assert fd.collect("paper-line", out, SWEEP) == 1
    assert (out / "sweep.csv").read_text().count("\n") > 1
