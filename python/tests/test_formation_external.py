"""A controller written in Python gives the same log bytes driving a robot through
`formation.Sim` as driving it through `formation run --external` (the real plant and agent
processes, the official iceoryx2 package): one kinematic and one dynamic case."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import uuid
from pathlib import Path

import pytest

import formation

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

import iceoryx2 as iox2  # noqa: E402
from formation_ipc import Types, join, load_ipc, open_commands, open_states, read  # noqa: E402

ROBOT = 1
DURATION = "0.5"


def law(own, par, l_d: float, phi_d: float, dynamic: bool, mass: float, inertia: float):
    """A plain proportional slot law: (v, w), or torques from them at the dynamic level."""
    c, s = math.cos(par[2]), math.sin(par[2])
    tx = par[0] + l_d * (c * math.cos(phi_d) - s * math.sin(phi_d))
    ty = par[1] + l_d * (s * math.cos(phi_d) + c * math.sin(phi_d))
    dx, dy = tx - own[0], ty - own[1]
    v = 0.8 * (dx * math.cos(own[2]) + dy * math.sin(own[2]))
    w = 1.5 * math.atan2(dy, dx) - 1.5 * own[2] if math.hypot(dx, dy) > 1 else 0.0
    v, w = max(-60.0, min(60.0, v)), max(-2.0, min(2.0, w))
    if dynamic:
        return mass * 20.0 * (v - own[3]), inertia * 20.0 * (w - own[4])
    return v, w


def through_sim(level: str, out: Path) -> bytes:
    """The run with robot 1 driven from Python through Sim; its log.bin."""
    sim = formation.Sim("paper-line", out=out, duration=DURATION, level=level)
    l_d, phi_d = sim.slots[ROBOT]
    m, i = sim.masses[ROBOT], sim.inertias[ROBOT]
    par_id = sim.parents[ROBOT]
    while not sim.done:
        st = sim.states
        own = [float(st[ROBOT][f]) for f in ("x", "y", "theta", "v", "w")]
        par = [float(st[par_id][f]) for f in ("x", "y", "theta", "v", "w")]
        cmd = law(own, par, l_d, phi_d, level == "dynamic", m, i)
        sim.step({ROBOT: cmd})
    sim.close()
    return (out / "log.bin").read_bytes()


def through_external(level: str, out: Path) -> bytes:
    """The same run multi-process, robot 1 driven over iceoryx2 by this process; its log.bin."""
    prefix = f"pyext{uuid.uuid4().hex[:10]}"
    cmd = [sys.executable, "-m", "formation", "run", "paper-line", "--external", str(ROBOT),
           "--out", str(out), "--duration", DURATION, "--level", level, "--no-plots", "-q",
           "--iox-prefix", prefix]
    env = dict(os.environ, FORMATION_PYTHON=sys.executable)
    proc = subprocess.Popen(cmd, env=env, stderr=subprocess.PIPE, text=True)
    try:
        drive(out, level)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    return (out / "log.bin").read_bytes()


def drive(out: Path, level: str) -> None:
    """The outside controller: states in, robot 1's command out, until the last step."""
    ipc = load_ipc(str(out), timeout=60)
    me = ipc["robots"][ROBOT]
    types = Types(ipc)
    node = join(ipc, f"pytest-external-{ROBOT}")
    sub, lst = open_states(node, ipc, types)
    pub, ntf = open_commands(node, ipc, types)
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
            own = [float(st[ROBOT][f]) for f in ("x", "y", "theta", "v", "w")]
            par = [float(st[me["parent"]][f]) for f in ("x", "y", "theta", "v", "w")]
            a, b = law(own, par, me["l_d"], me["phi_d"], level == "dynamic",
                       me["mass"], me["inertia"])
            c = types.Command(step=step, robot=ROBOT, link_fate=step)
            if level == "dynamic":
                c.tau_l, c.tau_a = a, b
            else:
                c.v_d, c.w_d = a, b
            sample = pub.loan_slice_uninit(1)
            sample.payload()[0] = c
            sample.assume_init().send()
            ntf.notify()
            nxt = step + 1


@pytest.mark.parametrize("level", ["kinematic", "dynamic"])
def test_python_controller_same_log_through_sim_and_external(tmp_path: Path, level: str):
    a = through_sim(level, tmp_path / "sim")
    b = through_external(level, tmp_path / "ext")
    assert len(a) == len(b)
    assert a == b, "the logs differ"
