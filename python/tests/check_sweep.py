"""Reads a sweep's sweep.parquet with pandas and checks it against sweep.csv and against every
run's own summary.json, bit for bit. Usage: check_sweep.py DIR '{"axis": "int"|"float"|"str"}'.

Run from the Rust suite (tests/tests/sweep.rs) with the pinned venv."""

import json
import pathlib
import sys

import pandas as pd
from pandas.api import types as pt

FOLLOWER = ["rms_err_l", "peak_err_l", "rms_err_phi", "max_err_phi", "final_err_l", "final_err_phi"]
KINDS = {"int": pt.is_integer_dtype, "float": pt.is_float_dtype, "str": pt.is_string_dtype}


def main(d: pathlib.Path, axes: dict) -> None:
    pq = pd.read_parquet(d / "sweep.parquet")
    csv = pd.read_csv(d / "sweep.csv")
    assert list(pq.columns) == list(csv.columns), (list(pq.columns), list(csv.columns))
    assert len(pq) == len(csv) > 0, (len(pq), len(csv))
    for name, kind in axes.items():
        assert KINDS[kind](pq[name].dtype), f"{name}: {pq[name].dtype}, not {kind}"
    assert pt.is_integer_dtype(pq["seed"].dtype), pq["seed"].dtype
    assert pt.is_bool_dtype(pq["within_band"].dtype), pq["within_band"].dtype
    assert pt.is_integer_dtype(pq["contacts"].dtype), pq["contacts"].dtype
    for col in FOLLOWER:
        assert (pq[col].to_numpy() == csv[col].to_numpy()).all(), f"{col}: parquet != csv"
    runs = set()
    for _, r in pq.iterrows():
        s = json.loads((d / "runs" / r["run"] / "summary.json").read_text())
        f = next(f for f in s["followers"] if f["id"] == r["follower"])
        for col in FOLLOWER:
            assert r[col] == f[col], (r["run"], col, r[col], f[col])
        assert bool(r["within_band"]) == f["within_band"], r["run"]
        near = s["contacts"]["robots"][int(r["follower"])]
        assert r["contacts"] == near["contacts"], (r["run"], r["contacts"], near)
        assert r["contact_s"] == near["contact_s"], (r["run"], r["contact_s"], near)
        if near["min_distance_px"] is None:
            assert pd.isna(r["min_distance_px"]), (r["run"], r["min_distance_px"])
        else:
            assert r["min_distance_px"] == near["min_distance_px"], (r["run"], near)
        assert r["leader_max_tracking_err"] == s["leader"]["max_tracking_err"], r["run"]
        assert r["seed"] == s["provenance"]["seed"], r["run"]
        assert r["status"] == "ok", r["run"]
        runs.add(r["run"])
    print(f"{len(pq)} rows of {len(runs)} runs match their summary.json")


if __name__ == "__main__":
    main(pathlib.Path(sys.argv[1]), json.loads(sys.argv[2]))
