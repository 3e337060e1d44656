"""A Foxglove WebSocket client of a live run (run by the Rust e2e tests, tests/tests/foxglove.rs).

    python foxglove_client.py URL RUN_DIR [--garbage] [--drop-after N] [--min-poses N]

Connects to URL with the subprotocol `foxglove.sdk.v1`, reads the server's `serverInfo` and
`advertise`, subscribes to `/robot_1/pose` and `/scene`, decodes their binary frames (op 0x01,
u32 LE subscription id, u64 LE log time [ns], protobuf) with `foxglove-schemas-protobuf`, and
reads until the server closes (the run ended). Then it checks every pose against RUN_DIR/log.bin
at the same simulated time, bit for bit, and the scene's robot_1 box against the pose of the same
time, and that the robot moved. Prints one JSON line of what it saw, with every advertised topic.

--garbage sends junk first (text that is not JSON, an unknown op, binary junk, a subscription to
a channel that does not exist) on one connection, which it then drops without a close
handshake, and then connects again. --drop-after N drops the connection without a close
handshake after N pose frames and checks nothing (a client that goes away mid-run).
"""

import argparse
import asyncio
import json
import struct
import sys
from pathlib import Path

import websockets
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

SUBPROTOCOL = "foxglove.sdk.v1"
TOPICS = {"/robot_1/pose": 1, "/scene": 2}


async def connect(url: str):
    ws = await websockets.connect(url, subprotocols=[SUBPROTOCOL], max_size=None)
    assert ws.subprotocol == SUBPROTOCOL, ws.subprotocol
    return ws


async def advertised(ws) -> dict:
    """Reads text messages until every topic in TOPICS is advertised; topic -> channel."""
    channels, info = {}, None
    while not all(t in channels for t in TOPICS):
        msg = json.loads(await asyncio.wait_for(ws.recv(), 30))
        if msg["op"] == "serverInfo":
            info = msg
        elif msg["op"] == "advertise":
            for c in msg["channels"]:
                channels[c["topic"]] = c
    assert info is not None, "no serverInfo before the advertisement"
    for topic in TOPICS:
        c = channels[topic]
        assert c["encoding"] == "protobuf", c
        assert c["schemaName"] in ("foxglove.PoseInFrame", "foxglove.SceneUpdate"), c
    return channels


async def subscribe(ws, channels: dict) -> None:
    subs = [{"id": sid, "channelId": channels[t]["id"]} for t, sid in TOPICS.items()]
    await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))


async def send_garbage(url: str) -> None:
    ws = await connect(url)
    await ws.send("this is not json {")
    await ws.send(json.dumps({"op": "no-such-op", "x": 1}))
    await ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 7, "channelId": 99999}]}))
    await ws.send(bytes([0x02, 0xFF, 0x00, 0x13, 0x37]) + bytes(range(256)))
    await asyncio.sleep(0.2)
    ws.transport.abort()  # gone without a close handshake


async def receive(url: str, drop_after: int | None) -> tuple[list, list, list]:
    """(poses, scenes, topics): lists of (log time [ns], decoded message) until the server
    closes, and every topic advertised meanwhile."""
    ws = await connect(url)
    channels = await advertised(ws)
    await subscribe(ws, channels)
    topics = set(channels)
    poses, scenes = [], []
    try:
        async for msg in ws:
            if isinstance(msg, str):
                m = json.loads(msg)
                if m.get("op") == "advertise":
                    topics.update(c["topic"] for c in m["channels"])
                continue
            op, sid, t = struct.unpack_from("<BIQ", msg)
            if op != 0x01:
                continue
            body = msg[13:]
            if sid == TOPICS["/robot_1/pose"]:
                poses.append((t, PoseInFrame.FromString(body)))
                if drop_after is not None and len(poses) >= drop_after:
                    ws.transport.abort()
                    break
            elif sid == TOPICS["/scene"]:
                scenes.append((t, SceneUpdate.FromString(body)))
    except websockets.ConnectionClosed:
        pass
    return poses, scenes, sorted(topics)


def check(run: Path, poses: list, scenes: list, topics: list, min_poses: int) -> dict:
    # Imported once the run is over: a client that starts slowly misses less of it.
    import numpy as np

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    import formation_log as fl
    log = fl.open_log(run)
    assert log.end == "complete", log.end
    dt = log.header["dt"]
    by_step = {int(s): i for i, s in enumerate(log.steps)}
    assert len(poses) >= min_poses, f"only {len(poses)} pose frames"
    steps = []
    for t, p in poses:
        step = round(t / (dt * 1e9))
        rec = log.records[by_step[step]]["robots"][1]
        assert p.frame_id == "world", p.frame_id
        pos = p.pose.position
        assert (pos.x, pos.y) == (float(rec["x"]), float(rec["y"])), (step, pos, rec["x"], rec["y"])
        yaw = 2 * np.arctan2(p.pose.orientation.z, p.pose.orientation.w)
        assert abs(fl._wrap(yaw - rec["theta"])) < 1e-12, (step, yaw, rec["theta"])
        assert p.timestamp.seconds * 10**9 + p.timestamp.nanos == t
        steps.append(step)
    assert steps == sorted(steps) and len(set(steps)) == len(steps), "poses out of order"
    xy = [(p.pose.position.x, p.pose.position.y) for _, p in poses]
    moved = float(np.hypot(xy[-1][0] - xy[0][0], xy[-1][1] - xy[0][1]))
    assert moved > 1.0, f"robot 1 moved {moved} px"
    pose_at = {t: p for t, p in poses}
    matched = 0
    for t, s in scenes:
        ids = {e.id: e for e in s.entities}
        assert {"robot_0", "robot_1", "slot_1"} <= set(ids), sorted(ids)
        if t in pose_at:
            c = ids["robot_1"].cubes[0].pose.position
            p = pose_at[t].pose.position
            assert (c.x, c.y) == (p.x, p.y), (t, c, p)
            matched += 1
    assert matched >= min_poses // 2, f"only {matched} scenes at the time of a pose"
    return {
        "poses": len(poses),
        "scenes": len(scenes),
        "first_step": steps[0],
        "last_step": steps[-1],
        "moved_px": moved,
        "scenes_matched": matched,
        "topics": topics,
    }


async def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("url")
    ap.add_argument("run", type=Path)
    ap.add_argument("--garbage", action="store_true")
    ap.add_argument("--drop-after", type=int)
    ap.add_argument("--min-poses", type=int, default=10)
    a = ap.parse_args()
    if a.garbage:
        await send_garbage(a.url)
    poses, scenes, topics = await receive(a.url, a.drop_after)
    if a.drop_after is not None:
        print(json.dumps({"dropped_after": len(poses)}))
        return
    print(json.dumps(check(a.run, poses, scenes, topics, a.min_poses)))


if __name__ == "__main__":
    asyncio.run(main())
