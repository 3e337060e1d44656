#!/usr/bin/env python3
"""Watch a live formation run: print (or with --plot, animate) every robot's pose.

    formation run paper-line --iox-prefix demo &      # or any run: its folder has ipc.json
    python python/formation_tap.py runs/paper-line            # print
    python python/formation_tap.py runs/paper-line --plot     # matplotlib animation

A tap takes one of the run's `--taps` slots on formation/states (iceoryx2 0.10.0, official
Python package; nothing of the project's code). It can attach and leave at any time and never
slows the run: the plant publishes with safe overflow, so a tap that falls behind only misses
steps; it wakes on the states event (docs/protocol.md).
"""

import argparse
import json
import sys
import time

import numpy as np
import iceoryx2 as iox2

from formation_ipc import Types, join, load_ipc, open_states, read


def samples(sub, lst, types, idle: float, rate: float):
    """Yields (step, last, states) of new steps until the last one, or until `idle` s pass
    without one (the run ended or was stopped). Wakes at most `rate` times a second: a tap that
    woke at every step would take CPU time from the run's own processes, and the plant sends a
    sleeping tap's listener nothing until it is drained again."""
    seen, quiet_since = -1, time.monotonic()
    while True:
        if rate > 0:
            time.sleep(1.0 / rate)
        try:
            lst.timed_wait(iox2.Duration.from_millis(50))
        except Exception:  # noqa: BLE001 - e.g. interrupted by a signal: check the queue anyway
            pass
        got = False
        while (s := sub.receive()) is not None:
            (step, _, last), st = read(s, types)
            del s
            if step <= seen:
                continue
            seen, got = step, True
            yield step, last, st
            if last:
                return
        now = time.monotonic()
        if got:
            quiet_since = now
        elif now - quiet_since > idle:
            print(f"tap: no new step for {idle} s; the run has ended", file=sys.stderr)
            return


def slot_errors(ipc, st):
    """(l - l_d, wrapped phi - phi_d) of every follower, in its parent's frame."""
    out = {}
    for r in ipc["robots"]:
        if r["parent"] is None:
            continue
        own, par = st[r["id"]], st[r["parent"]]
        c, s = np.cos(par["theta"]), np.sin(par["theta"])
        dx, dy = own["x"] - par["x"], own["y"] - par["y"]
        lx, ly = dx * c + dy * s, -dx * s + dy * c
        e_phi = (np.arctan2(ly, lx) - r["phi_d"] + np.pi) % (2 * np.pi) - np.pi
        out[r["id"]] = (np.hypot(lx, ly) - r["l_d"], e_phi)
    return out


def print_loop(ipc, gen, every: float, jsonl):
    last_print = 0.0
    for step, last, st in gen:
        if jsonl:
            # Floats as printed by Python round-trip; "bits" are their IEEE 754 bits, exact.
            xyt = np.stack([st["x"], st["y"], st["theta"]], axis=1)
            jsonl.write(json.dumps({"step": step, "x": st["x"].tolist(), "y": st["y"].tolist(),
                                    "theta": st["theta"].tolist(),
                                    "bits": xyt.view(np.uint64).tolist()}) + "\n")
        now = time.monotonic()
        if now - last_print >= every or last:
            last_print = now
            errs = slot_errors(ipc, st)
            poses = "  ".join(
                f"{i}:({x:7.1f},{y:7.1f},{th:+.2f})"
                + (f" e_l {errs[i][0]:+6.1f} e_phi {errs[i][1]:+.3f}" if i in errs else "")
                for i, (x, y, th) in enumerate(zip(st["x"], st["y"], st["theta"])))
            print(f"step {step:>8} t {step * ipc['dt']:8.3f} s  {poses}", flush=True)


def plot_loop(ipc, gen):
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation

    n = len(ipc["robots"])
    trails = [[] for _ in range(n)]
    fig, ax = plt.subplots()
    ax.set_aspect("equal")
    ax.set_title(f"{ipc['scenario']} (live, prefix {ipc['prefix']})")
    lines = [ax.plot([], [], lw=1)[0] for _ in range(n)]
    arrows = ax.quiver(np.zeros(n), np.zeros(n), np.ones(n), np.zeros(n), angles="xy")
    text = ax.text(0.02, 0.97, "", transform=ax.transAxes, va="top")
    state = {"done": False}

    def update(_):
        latest = None
        t_end = time.monotonic() + 0.03
        while not state["done"] and time.monotonic() < t_end:
            try:
                latest = next(gen)
            except StopIteration:
                state["done"] = True
        if latest is None:
            return lines
        step, _, st = latest
        for i in range(n):
            trails[i].append((st["x"][i], st["y"][i]))
            xs, ys = zip(*trails[i][-2000:])
            lines[i].set_data(xs, ys)
        arrows.set_offsets(np.c_[st["x"], st["y"]])
        arrows.set_UVC(np.cos(st["theta"]), np.sin(st["theta"]))
        text.set_text(f"step {step}  t = {step * ipc['dt']:.2f} s")
        ax.relim()
        ax.autoscale_view()
        return lines

    _anim = FuncAnimation(fig, update, interval=50, cache_frame_data=False)
    plt.show()


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", help="the run folder (or its ipc.json)")
    ap.add_argument("--plot", action="store_true", help="animate with matplotlib")
    ap.add_argument("--every", type=float, default=0.5, help="print every this many s")
    ap.add_argument("--jsonl", help="write every step received to this file (JSON lines)")
    ap.add_argument("--count", type=int, default=0, help="stop after this many steps (0: never)")
    ap.add_argument("--idle", type=float, default=10.0,
                    help="stop when no new step came for this long [s]")
    ap.add_argument("--rate", type=float, default=50.0,
                    help="wake at most this many times a second (0: at every step)")
    ap.add_argument("--name", default="tap", help="iceoryx2 node name")
    a = ap.parse_args()

    ipc = load_ipc(a.run)
    types = Types(ipc)
    node = join(ipc, a.name)
    sub, lst = open_states(node, ipc, types)
    print(f"tap: attached to {ipc['scenario']} (prefix {ipc['prefix']}, wake {ipc['wake']})",
          file=sys.stderr, flush=True)
    gen = samples(sub, lst, types, a.idle, a.rate)
    if a.count:
        gen = (s for s, _ in zip(gen, range(a.count)))
    if a.plot:
        plot_loop(ipc, gen)
    else:
        with open(a.jsonl, "w", encoding="utf-8") if a.jsonl else _Null() as f:
            print_loop(ipc, gen, a.every, f if a.jsonl else None)


class _Null:
    def __enter__(self):
        return None

    def __exit__(self, *_):
        return False


if __name__ == "__main__":
    main()
