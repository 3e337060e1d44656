"""Read a formation run's log (log.bin, format 2) with numpy alone, and its exports with pandas.

    import formation.log as fl               # or `import formation_log as fl`, the same
    log = fl.open_log("runs/paper-line")     # numpy memmap, one record per logged step
    log.records["robots"]["x"][:, 1]          # x of robot 1 at every logged step [px]
    df = log.to_pandas()                      # one row per (step, robot) with derived columns

The whole format is in docs/log-format.md; the core of this reader is three lines:

    off = int.from_bytes(open(p, "rb").read(16)[8:], "little")
    hdr = json.loads(open(p, "rb").read(off)[16:])
    rec = np.memmap(p, dtype=record_dtype(hdr), mode="r", offset=off, shape=(n,))

A log of a killed run may end with a partial record: the reader keeps every complete one and
says where the log ends (`Log.end`). A live `formation.Sim` hands over its header and records
as bytes; `records_from_bytes` makes the same structured array of them.

    python -m formation.log RUN_DIR          prints the header's gist and the last step's rows
"""

from __future__ import annotations

import json
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import pandas

MAGIC = b"FMLOG\0\0"
VERSION = 2


def entry_dtype(hdr: dict) -> np.dtype:
    """The numpy dtype of one robot's entry, from the header's field list."""
    fields = hdr["entry"]
    return np.dtype(
        {
            "names": [f["name"] for f in fields],
            "formats": [f["dtype"] for f in fields],
            "offsets": [f["offset"] for f in fields],
            "itemsize": hdr["entry_bytes"],
        }
    )


def record_dtype(hdr: dict) -> np.dtype:
    """The numpy dtype of one record: the step, then one entry per robot."""
    return np.dtype([("step", "<u8"), ("robots", entry_dtype(hdr), (len(hdr["robots"]),))])


def _decimal_time(steps: np.ndarray, dt: float) -> np.ndarray:
    """t = step * dt as the double nearest the exact decimal (what the CSV export prints).

    dt = mant / 10^d; step * mant and 10^d are exact doubles (below 2^53), and one IEEE division
    rounds their quotient correctly.
    """
    text = repr(float(dt))
    if "e" in text or "." not in text:
        return steps * dt
    frac = text.split(".")[1].rstrip("0")
    mant, scale = int(text.split(".")[0] + frac), 10 ** len(frac)
    return (steps.astype(np.float64) * mant) / scale


@dataclass
class Log:
    """An opened log: its JSON header, its complete records, and how it ends."""

    path: Path
    header: dict
    records: np.ndarray
    end: str

    @property
    def steps(self) -> np.ndarray:
        """Step index of every record."""
        return self.records["step"]

    @property
    def t(self) -> np.ndarray:
        """Time of every record [s]."""
        return _decimal_time(self.steps, self.header["dt"])

    def to_pandas(self) -> pandas.DataFrame:
        """One row per (step, robot), the CSV export's columns (derived ones included); imports pandas."""
        import pandas as pd

        hdr, rec = self.header, self.records
        n = len(hdr["robots"])
        ent = rec["robots"]
        cols = {
            "step": np.repeat(rec["step"], n).astype(np.int64),
            "t": np.repeat(self.t, n),
            "robot": np.tile(np.arange(n), len(rec)),
        }
        cols["parent"] = np.full(len(rec) * n, np.nan)  # filled by _derived, in column order
        for name in ["x", "y", "theta", "v", "w", "a_v", "a_w", "mode", "v_d", "w_d", "r_v",
                     "r_w", "tau_l", "tau_a", "m_hat", "i_hat", "parent_age"]:
            cols[name] = ent[name].reshape(-1)
        cols.update(_derived(hdr, rec))
        return pd.DataFrame(cols)


def _wrap(a: np.ndarray) -> np.ndarray:
    """Wrap to (-pi, pi], as the simulator does (one whole turn, then atan2)."""
    a = np.asarray(a, dtype=float)
    out = np.where(a > np.pi, a - 2 * np.pi, np.where(a <= -np.pi, a + 2 * np.pi, a))
    bad = (out <= -np.pi) | (out > np.pi)
    if bad.any():
        w = np.arctan2(np.sin(a[bad]), np.cos(a[bad]))
        out[bad] = np.where(w <= -np.pi, np.pi, w)
    return out


def _separation_bearing(own: np.ndarray, par: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(l, phi) of control-laws.md eq 1: the offset to the parent in the parent's frame."""
    s, c = np.sin(par["theta"]), np.cos(par["theta"])
    dx, dy = own["x"] - par["x"], own["y"] - par["y"]
    lx, ly = dx * c + dy * s, -dx * s + dy * c
    return np.hypot(lx, ly), np.arctan2(ly, lx)


def tree(hdr: dict, rec: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each robot's parent, l_d [px] and phi_d [rad] at every record, shape (records, robots).

    The header's robots give the tree at step 0 and its `tree_changes` (docs/log-format.md) how
    events change it: a new slot, a new parent (its slot given, or taken where the robot is at
    that step, from that step's record), a failure (NaN from then on, as for the leader).
    """
    ent = rec["robots"]
    k, n = len(rec), len(hdr["robots"])
    parent = np.full((k, n), np.nan)
    l_d, phi_d = np.full((k, n), np.nan), np.full((k, n), np.nan)
    for i, r in enumerate(hdr["robots"]):
        if r["parent"] is not None:
            parent[:, i], l_d[:, i], phi_d[:, i] = r["parent"], r["l_d"], r["phi_d"]
    for ch in hdr.get("tree_changes", []):
        i, j = ch["robot"], int(np.searchsorted(rec["step"], ch["step"]))
        if ch["change"] == "fail":
            parent[j:, i] = l_d[j:, i] = phi_d[j:, i] = np.nan
            continue
        if ch["change"] == "parent":
            p = ch["parent"]
            parent[j:, i] = p
            if "l_d" not in ch and j < k:
                l, phi = _separation_bearing(ent[j, i], ent[j, p])
                ch = {**ch, "l_d": float(l), "phi_d": float(phi)}
        if "l_d" in ch:
            l_d[j:, i], phi_d[j:, i] = ch["l_d"], ch["phi_d"]
    return parent, l_d, phi_d


def _derived(hdr: dict, rec: np.ndarray) -> dict:
    """Parent, l, phi, errors and link fate per (step, robot), NaN for the leader and for a robot
    whose controller has stopped."""
    ent = rec["robots"]
    k, n = len(rec), len(hdr["robots"])
    parent, l_d, phi_d = tree(hdr, rec)
    out = {c: np.full((k, n), np.nan) for c in
           ["link_dropped", "link_delay", "l", "phi", "err_l", "err_phi"]}
    rows = np.arange(k)
    for i in range(n):
        has = ~np.isnan(parent[:, i])
        if not has.any():
            continue
        par = ent[rows, np.where(has, parent[:, i], 0).astype(np.int64)]
        l, phi = _separation_bearing(ent[:, i], par)
        fate = ent[:, i]["link_fate"]
        dropped = fate == np.iinfo(np.uint64).max
        # The final step carries an idle command (fate 0): its delay saturates at 0, as in Rust.
        delay = np.where(fate >= rec["step"], fate - np.minimum(fate, rec["step"]), 0)
        cols = {
            "link_dropped": dropped.astype(float),
            "link_delay": np.where(dropped, np.nan, delay.astype(float)),
            "l": l,
            "phi": phi,
            "err_l": l - l_d[:, i],
            "err_phi": _wrap(phi - phi_d[:, i]),
        }
        for name, v in cols.items():
            out[name][:, i] = np.where(has, v, np.nan)
    out = {name: v.reshape(-1) for name, v in out.items()}
    out["parent"] = parent.reshape(-1)
    return out


def open_log(path: str | os.PathLike) -> Log:
    """Opens `path` (a run folder or its log.bin) as a numpy memmap of its complete records."""
    p = Path(path)
    if p.is_dir():
        p = p / "log.bin"
    with open(p, "rb") as f:
        head = f.read(16)
        if len(head) < 16 or head[:7] != MAGIC:
            raise ValueError(f"{p}: not a formation log")
        if head[7] != VERSION:
            raise ValueError(f"{p}: log format version {head[7]}; this reader reads version 2")
        off = int.from_bytes(head[8:16], "little")
        hdr = json.loads(f.read(off - 16))
    dtype = record_dtype(hdr)
    size = os.path.getsize(p) - off
    count, trailing = divmod(size, dtype.itemsize)
    records = np.memmap(p, dtype=dtype, mode="r", offset=off, shape=(count,)) if count else np.zeros(0, dtype)
    last = int(records["step"][-1]) if count else None
    if trailing:
        end = f"torn: ends at step {last} of {hdr['steps']}; a partial record of {trailing} bytes left out"
    elif last == hdr["steps"]:
        end = "complete"
    else:
        end = f"stopped: ends at step {last} of {hdr['steps']}"
    return Log(p, hdr, records, end)


def records_from_bytes(header: str | bytes | dict, data: bytes) -> np.ndarray:
    """The structured array (dtype `record_dtype(header)`) of `data`, whole records of log.bin.

    `header` is the log's JSON header (text or parsed). The array is a read-only view of `data`,
    one element per record; a trailing partial record is refused.
    """
    hdr = header if isinstance(header, dict) else json.loads(header)
    dtype = record_dtype(hdr)
    count, trailing = divmod(len(data), dtype.itemsize)
    if trailing:
        raise ValueError(f"{len(data)} bytes are not whole records of {dtype.itemsize} bytes")
    return np.frombuffer(data, dtype=dtype, count=count)


def records_from_image(data: bytes) -> tuple[dict, np.ndarray]:
    """(header, records) of `data`, a whole log.bin file's bytes (magic, header, records).

    The records are a read-only view of `data`'s complete records (a trailing partial one is
    left out, as `open_log` does).
    """
    if len(data) < 16 or data[:7] != MAGIC:
        raise ValueError("not a formation log")
    if data[7] != VERSION:
        raise ValueError(f"log format version {data[7]}; this reader reads version 2")
    off = int.from_bytes(data[8:16], "little")
    hdr = json.loads(data[16:off])
    dtype = record_dtype(hdr)
    count = (len(data) - off) // dtype.itemsize
    return hdr, np.frombuffer(data, dtype=dtype, count=count, offset=off)


def main(argv: list[str] | None = None) -> int:
    """Prints a run's log gist and its last step's rows (`python -m formation.log RUN_DIR`)."""
    argv = sys.argv[1:] if argv is None else argv
    log = open_log(argv[0] if argv else "runs/paper-line")
    print(f"{log.path}: {log.header['scenario']}, {len(log.header['robots'])} robots, "
          f"{len(log.records)} records ({log.end})")
    print(log.to_pandas().tail(len(log.header["robots"])).to_string())
    return 0


if __name__ == "__main__":
    sys.exit(main())
