"""Checks a run folder's log and exports against each other (run by the Rust e2e test).

    python check_exports.py RUN_DIR

RUN_DIR holds log.bin, summary.json and the exports log.csv, log.parquet, log.mcap of the
whole log (`formation export RUN_DIR --format csv,parquet,mcap`). Exits non-zero on the first
mismatch.
"""

import json
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import formation_log as fl  # noqa: E402


def check_reader_equals_csv(run: Path, csv: pd.DataFrame) -> None:
    log = fl.open_log(run)
    assert log.end == "complete", log.end
    df = log.to_pandas()
    assert list(df.columns) == list(csv.columns), (list(df.columns), list(csv.columns))
    assert len(df) == len(csv), (len(df), len(csv))
    for c in csv.columns:
        a = df[c].to_numpy(dtype=np.float64)
        b = csv[c].to_numpy(dtype=np.float64)
        same = (a.view(np.uint64) == b.view(np.uint64)) | (np.isnan(a) & np.isnan(b))
        if c in ("l", "phi", "err_l", "err_phi"):
            # numpy's sin/cos/atan2 may differ from Rust's libm in the last bit.
            close = np.isclose(a, b, rtol=1e-12, atol=1e-9) | (np.isnan(a) & np.isnan(b))
            assert close.all(), (c, np.flatnonzero(~close)[:5])
        else:
            assert same.all(), (c, np.flatnonzero(~same)[:5], a[~same][:3], b[~same][:3])
    print(f"reader == csv: {len(df)} rows x {len(df.columns)} columns, bit for bit")


def check_parquet_equals_csv(run: Path, csv: pd.DataFrame) -> None:
    pq = pd.read_parquet(run / "log.parquet")
    assert list(pq.columns) == list(csv.columns)
    pd.testing.assert_frame_equal(pq.astype("float64"), csv.astype("float64"), check_exact=True)
    print(f"parquet == csv: {len(pq)} rows, exact")


def check_mcap(run: Path, csv: pd.DataFrame) -> None:
    """log.mcap read back with the official reader and mcap-protobuf-support: every channel of
    the live view, one protobuf message per logged step on each, final poses = summary.json."""
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    summary = json.loads((run / "summary.json").read_text())
    robots = summary["robots"]
    followers = [r["id"] for r in robots if r["parent"] is not None]
    steps = csv["step"].nunique()
    counts, last, events = Counter(), {}, []
    schemas = {"/tf": "foxglove.FrameTransforms", "/scene": "foxglove.SceneUpdate"}
    with open(run / "log.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            assert channel.message_encoding == "protobuf", channel.message_encoding
            counts[channel.topic] += 1
            if channel.topic.endswith("/pose"):
                assert schema.name == "foxglove.PoseInFrame", schema.name
                last[channel.topic] = decoded
            elif channel.topic in schemas:
                assert schema.name == schemas[channel.topic], schema.name
            elif channel.topic == "/links":
                # A follower that failed has no link from its failure on.
                assert set(link.follower for link in decoded.links) <= set(followers)
            elif channel.topic.endswith("/error"):
                assert np.isfinite(decoded.err_l) and np.isfinite(decoded.err_phi)
            elif channel.topic == "/events":
                assert schema.name == "foxglove.Log", schema.name
                events.append(decoded.message)
    want = Counter({"/tf": steps, "/scene": steps, "/links": steps})
    for r in robots:
        want[f"/robot_{r['id']}/pose"] = steps
        want[f"/robot_{r['id']}/command"] = steps
    for i in followers:
        # One per logged step with errors (the CSV's are empty once a follower has failed).
        rows = csv[(csv["robot"] == i) & csv["err_l"].notna()]
        want[f"/robot_{i}/error"] = rows["step"].nunique()
    planned = summary.get("events", [])
    if planned:
        want["/events"] = len(planned)
    assert counts == want, (counts, want)
    for message, e in zip(events, planned):
        assert message.endswith(e["what"]) and f"(step {e['step']})" in message, (message, e)
    for r in robots:
        p = last[f"/robot_{r['id']}/pose"].pose
        fp = r["final_pose"]
        assert p.position.x == fp["x"] and p.position.y == fp["y"], (p, fp)
        yaw = 2 * np.arctan2(p.orientation.z, p.orientation.w)
        assert abs(fl._wrap(yaw - fp["theta"])) < 1e-12, (yaw, fp["theta"])
    print(f"mcap: {sum(counts.values())} protobuf messages on {len(counts)} channels; "
          "final poses = summary.json")


def main() -> None:
    run = Path(sys.argv[1])
    csv = pd.read_csv(run / "log.csv")
    check_reader_equals_csv(run, csv)
    check_parquet_equals_csv(run, csv)
    check_mcap(run, csv)


if __name__ == "__main__":
    main()
