#!/usr/bin/env python3
"""Drive one follower of a live formation run with a plain l-phi law, from outside.

    formation run paper-line --external 1 --out runs/ext &
    python python/external_follower.py runs/ext --robot 1

The run starts no agent for robot 1 and waits (--external-timeout, 30 s) for this process.
Every step k it reads the states of step k from formation/states (woken by the states event),
computes robot 1's command from its own and its parent's state, publishes it on
formation/commands with step = k and notifies the commands event; the plant integrates step k
once it holds every robot's command of step k (docs/protocol.md). Only the official iceoryx2
package and numpy: nothing of the project's code.

The law (feedback linearisation of a point d ahead of the robot, the l-phi controller of Desai
et al. written in Cartesian form): the slot is s = p_parent + R(theta_parent) l_d [cos phi_d,
sin phi_d]; the point h = p + d [cos theta, sin theta] is driven to s + d [cos theta_parent, sin
theta_parent] with u = s_dot + k (target - h), and (v, w) = (e_theta . u, e_theta_perp . u / d).
At the dynamic level a velocity loop with the true m, I of ipc.json turns (v, w) into
(tau_l, tau_a).
"""

import argparse
import random
import sys
import time

import numpy as np
import iceoryx2 as iox2

from formation_ipc import Types, join, load_ipc, open_commands, open_states, read

D = 10.0        # control point ahead of the axle [px]
K = 0.8         # position gain [1/s]
V_MAX = 60.0    # |v| bound [px/s]
W_MAX = 2.0     # |w| bound [rad/s]
K_V = 20.0      # velocity loop gains (dynamic level) [1/s]
K_W = 20.0


def l_phi(own, par, l_d, phi_d):
    """(v_d, w_d) that bring `own` to the slot (l_d, phi_d) of `par` (numpy records)."""
    cp, sp = np.cos(par["theta"]), np.sin(par["theta"])
    rot = np.array([[cp, -sp], [sp, cp]])
    rel = rot @ (l_d * np.array([np.cos(phi_d), np.sin(phi_d)])) + D * np.array([cp, sp])
    target = np.array([par["x"], par["y"]]) + rel
    target_dot = par["v"] * np.array([cp, sp]) + par["w"] * np.array([-rel[1], rel[0]])
    ct, st = np.cos(own["theta"]), np.sin(own["theta"])
    u = target_dot + K * (target - np.array([own["x"] + D * ct, own["y"] + D * st]))
    v, w = ct * u[0] + st * u[1], (-st * u[0] + ct * u[1]) / D
    return float(np.clip(v, -V_MAX, V_MAX)), float(np.clip(w, -W_MAX, W_MAX))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", help="the run folder (or its ipc.json)")
    ap.add_argument("--robot", type=int, required=True, help="the follower to drive")
    ap.add_argument("--stop-at", type=int, default=None,
                    help="leave without sending the command of this step (to see the run fail)")
    # Misbehaviours, to see the run refuse them (docs/protocol.md, "What an outside controller
    # may send"); --jitter-ms only changes the timing, never the log.
    ap.add_argument("--also-robot", type=int, default=None,
                    help="also send this robot's command every step (not ours: the run stops)")
    ap.add_argument("--ahead", type=int, default=0,
                    help="also send commands stamped with the next AHEAD steps (the run stops)")
    ap.add_argument("--ahead-first", action="store_true",
                    help="send the --ahead commands before this step's own")
    ap.add_argument("--jitter-ms", type=float, default=0.0,
                    help="sleep a random 0..JITTER ms before each command (timing only)")
    a = ap.parse_args()

    ipc = load_ipc(a.run)
    me = ipc["robots"][a.robot]
    if not me["external"] or me["parent"] is None:
        sys.exit(f"robot {a.robot} is not an external follower of this run (--external)")
    par_id, dynamic = me["parent"], ipc["level"] == "dynamic"
    types = Types(ipc)
    node = join(ipc, f"external-{a.robot}")
    # The states subscriber first: the plant starts step 0 once every commands publisher is
    # there, so whoever publishes commands is sure to see the states of step 0.
    sub, lst = open_states(node, ipc, types)
    pub, ntf = open_commands(node, ipc, types)
    print(f"external: driving robot {a.robot} of {ipc['scenario']}", file=sys.stderr, flush=True)
    nxt = 0
    while True:
        lst.timed_wait(iox2.Duration.from_millis(10))
        while (s := sub.receive()) is not None:
            (step, _, last), st = read(s, types)
            del s
            if step < nxt:
                continue
            if last:
                return
            if step == a.stop_at:
                print(f"external: leaving at step {step}", file=sys.stderr)
                return
            own, par = st[a.robot], st[par_id]
            v_d, w_d = l_phi(own, par, me["l_d"], me["phi_d"])
            cmd = types.Command(step=step, robot=a.robot, v_d=v_d, w_d=w_d, link_fate=step)
            if dynamic:
                cmd.tau_l = me["mass"] * K_V * (v_d - own["v"])
                cmd.tau_a = me["inertia"] * K_W * (w_d - own["w"])
                cmd.m_hat, cmd.i_hat = me["mass"], me["inertia"]
            if a.jitter_ms > 0:
                time.sleep(random.uniform(0, a.jitter_ms) / 1e3)
            early = [types.Command(step=step + j, robot=a.robot, v_d=v_d, w_d=w_d)
                     for j in range(1, a.ahead + 1)]
            extra = [] if a.also_robot is None else [
                types.Command(step=step, robot=a.also_robot, v_d=v_d, w_d=w_d)]
            for c in (early + [cmd] if a.ahead_first else [cmd] + early) + extra:
                sample = pub.loan_slice_uninit(1)
                sample.payload()[0] = c
                sample.assume_init().send()
                ntf.notify()
            nxt = step + 1


if __name__ == "__main__":
    main()
