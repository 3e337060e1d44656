"""Join a live formation run from Python with the official iceoryx2 package (0.10.0) only.

Everything comes from the run folder's ipc.json (written by `formation run` before the plant
starts): the iceoryx2 prefix, the service names, the payload type names and their field
layouts, the robots and their parents. docs/protocol.md describes the protocol.

    ipc = load_ipc("runs/paper-line")          # the run folder or its ipc.json
    node = join(ipc, "my-tap")
    sub, lst = open_states(node, ipc)
"""

import ctypes
import json
import os
import time

import numpy as np
import iceoryx2 as iox2

_CTYPES = {"<f8": ctypes.c_double, "<u8": ctypes.c_uint64, "<u4": ctypes.c_uint32}


def _struct(name: str, layout: dict):
    """A ctypes structure for a payload of ipc.json whose iceoryx2 type name is the Rust one."""
    type_name = layout["type_name"]
    cls = type(name, (ctypes.Structure,), {
        "_fields_": [(f["name"], _CTYPES[f["dtype"]]) for f in layout["fields"]],
        "type_name": staticmethod(lambda: type_name),
    })
    assert ctypes.sizeof(cls) == layout["size"], f"{name}: size differs from ipc.json"
    for f in layout["fields"]:
        assert getattr(cls, f["name"]).offset == f["offset"], f"{name}.{f['name']}: offset"
    return cls


def dtype(layout: dict) -> np.dtype:
    """The numpy dtype of a payload of ipc.json."""
    return np.dtype({
        "names": [f["name"] for f in layout["fields"]],
        "formats": [f["dtype"] for f in layout["fields"]],
        "offsets": [f["offset"] for f in layout["fields"]],
        "itemsize": layout["size"],
    })


def load_ipc(path: str, timeout: float = 30.0) -> dict:
    """ipc.json of a run folder (or the file itself), waiting up to `timeout` s for it."""
    if os.path.isdir(path) or not path.endswith(".json"):
        path = os.path.join(path, "ipc.json")
    end = time.monotonic() + timeout
    while True:
        try:
            with open(path, encoding="utf-8") as f:
                ipc = json.load(f)
            ipc["_path"] = path
            return ipc
        except (FileNotFoundError, json.JSONDecodeError):
            if time.monotonic() > end:
                raise SystemExit(f"{path}: no ipc.json within {timeout} s; is the run started?")
            time.sleep(0.05)


class Types:
    """The ctypes structures of a run's payloads."""

    def __init__(self, ipc: dict):
        t = ipc["types"]
        self.RobotState = _struct("RobotState", t["RobotState"])
        self.StatesHeader = _struct("StatesHeader", t["StatesHeader"])
        self.Command = _struct("Command", t["Command"])
        self.state_dtype = dtype(t["RobotState"])
        self.command_dtype = dtype(t["Command"])


def join(ipc: dict, name: str):
    """A node under the run's prefix."""
    iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
    cfg = iox2.config.default()
    cfg.global_cfg.prefix = iox2.FileName.new(ipc["prefix"])
    return (iox2.NodeBuilder.new().name(iox2.NodeName.new(name)).config(cfg)
            .create(iox2.ServiceType.Ipc))


def _retry(what: str, fn, timeout: float):
    """fn() until it stops failing (the orchestrator creates the services before ipc.json, but
    a stale ipc.json of an earlier run may name a prefix that is gone)."""
    end = time.monotonic() + timeout
    while True:
        try:
            return fn()
        except Exception as e:  # noqa: BLE001 - iceoryx2 raises one class per failure
            if time.monotonic() > end:
                raise SystemExit(f"{what}: {e!r}") from e
            time.sleep(0.05)


def open_states(node, ipc: dict, types: Types, timeout: float = 30.0):
    """A subscriber and a listener of formation/states: the states of every robot, one slice
    per step, and the event notified after each step."""
    s = ipc["services"]["states"]
    states = _retry("open formation/states", lambda: node.service_builder(
        iox2.ServiceName.new(s["name"])).publish_subscribe(iox2.Slice[types.RobotState])
        .user_header(types.StatesHeader).open(), timeout)
    ev = _retry("open the states event", lambda: node.service_builder(
        iox2.ServiceName.new(s["event"])).event().open(), timeout)
    sub = states.subscriber_builder().create()
    lst = ev.listener_builder().create()
    return sub, lst


def open_commands(node, ipc: dict, types: Types, timeout: float = 30.0):
    """A publisher and a notifier of formation/commands (external controllers)."""
    c = ipc["services"]["commands"]
    cmds = _retry("open formation/commands", lambda: node.service_builder(
        iox2.ServiceName.new(c["name"])).publish_subscribe(iox2.Slice[types.Command])
        .open(), timeout)
    ev = _retry("open the commands event", lambda: node.service_builder(
        iox2.ServiceName.new(c["event"])).event().open(), timeout)
    pub = cmds.publisher_builder().initial_max_slice_len(1).create()
    ntf = ev.notifier_builder().create()
    return pub, ntf


def read(sample, types: Types):
    """(header fields, states as a numpy array) of a states sample, copied out of it."""
    h = sample.user_header().contents
    # The header's count: the Python binding's slice length of a received sample is in bytes.
    n = int(h.robots)
    raw = ctypes.string_at(sample.payload_ptr, n * ctypes.sizeof(types.RobotState))
    return (int(h.step), int(h.robots), int(h.last)), np.frombuffer(raw, types.state_dtype)
