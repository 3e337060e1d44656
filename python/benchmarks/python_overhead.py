#!/usr/bin/env python3
"""What Python costs on top of the Rust core (issue 30, item 4), measured beside it in one run.

    .venv/bin/python python/benchmarks/python_overhead.py [--repeats 5] [--formation target/release/formation]

1. `Sim.step` of chain-10 (kinematic) with every follower driven from Python, one call per step,
   against the same steps taken inside Rust (`Sim.step(None, steps=S)`): the difference per step
   is what the Python side adds (target: at most 3 us).
2. `FormationEnv.step` of chain-10 (one learning follower): env steps per second (target: at
   least 50,000).
3. `formation.run("chain-100", followers=999, ...)` in-process against the command line's
   `formation run ... --in-process` with the same options (target: no slower).

Each figure is given as the range over `--repeats` invocations, not the best one.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

import formation
from formation.envs import FormationEnv

STEPS = 20_000


def sim_step_overhead(tmp: Path) -> tuple[float, float]:
    """(Rust-only us/step, Python-driven us/step) over STEPS steps of kinematic chain-10."""
    kw = {"duration": STEPS * 0.0005, "dt": 0.0005, "level": "kinematic", "log_every": 1000}
    with formation.Sim("chain-10", out=tmp / "rust", **kw) as sim:
        t = time.perf_counter()
        sim.step(None, steps=STEPS)
        rust = (time.perf_counter() - t) / STEPS
    with formation.Sim("chain-10", out=tmp / "py", **kw) as sim:
        cmds = {i: (5.0, 0.0) for i in range(1, sim.robots)}
        step = sim.step
        t = time.perf_counter()
        for _ in range(STEPS):
            step(cmds)
        py = (time.perf_counter() - t) / STEPS
    return rust * 1e6, py * 1e6


def env_steps_per_s() -> float:
    """FormationEnv.step calls per second on chain-10, a fixed action."""
    env = FormationEnv("chain-10", duration=STEPS * 0.0005, dt=0.0005, level="kinematic")
    env.reset(seed=0)
    a = np.zeros(2, dtype=np.float32)
    n, t = 0, time.perf_counter()
    while True:
        _, _, term, trunc, _ = env.step(a)
        n += 1
        if term or trunc:
            break
    rate = n / (time.perf_counter() - t)
    env.close()
    return rate


def run_against_cli(tmp: Path, exe: str) -> tuple[float, float]:
    """(formation.run wall [s], `formation run --in-process` wall [s]) of chain-100 at N = 1,000."""
    opts = ["--followers", "999", "--duration", "1", "--log-every", "100", "--no-plots", "-q"]
    t = time.perf_counter()
    formation.run("chain-100", out=tmp / "api", followers=999, duration=1, log_every=100,
                  plots=False)
    api = time.perf_counter() - t
    t = time.perf_counter()
    subprocess.run([exe, "run", "chain-100", "--in-process", "--out", str(tmp / "cli"), *opts],
                   check=True)
    cli = time.perf_counter() - t
    return api, cli


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--formation", default=shutil.which("formation") or "formation",
                    help="the formation binary to compare formation.run with")
    a = ap.parse_args()
    rows: dict[str, list[float]] = {k: [] for k in
                                    ("rust", "py", "extra", "env", "api", "cli", "ratio")}
    for _ in range(a.repeats):
        with tempfile.TemporaryDirectory(prefix="formation-bench-") as d:
            tmp = Path(d)
            rust, py = sim_step_overhead(tmp)
            api, cli = run_against_cli(tmp, a.formation)
        rows["rust"].append(rust)
        rows["py"].append(py)
        rows["extra"].append(py - rust)
        rows["env"].append(env_steps_per_s())
        rows["api"].append(api)
        rows["cli"].append(cli)
        rows["ratio"].append(api / cli)

    def rng(k: str, f: str) -> str:
        return f"{min(rows[k]):{f}} - {max(rows[k]):{f}}"

    print(f"over {a.repeats} invocations (range, not the best):")
    print(f"  Sim.step chain-10, in Rust only        {rng('rust', '.2f')} us/step")
    print(f"  Sim.step chain-10, 9 followers from Py {rng('py', '.2f')} us/step")
    print(f"  Python's extra per step                {rng('extra', '.2f')} us (target <= 3)")
    print(f"  FormationEnv.step                      {rng('env', ',.0f')} steps/s (target >= 50,000)")
    print(f"  formation.run chain-100 N=1000, 1 s    {rng('api', '.2f')} s")
    print(f"  formation run --in-process, same       {rng('cli', '.2f')} s")
    print(f"  ratio (api / command line)             {rng('ratio', '.2f')} (target <= 1)")


if __name__ == "__main__":
    main()
