"""Random search over a linear policy for one learning follower of `FormationEnv`.

    python examples/random_search.py [--iterations 8] [--directions 6] [--seed 0]

The policy is a = bounds * clip(M z, -1, 1), z the observation divided by fixed scales (so every
entry is about 1 near the slot), M a 2 x 10 matrix starting at zero (doing nothing). Each
iteration tries `directions` random perturbations of M in both signs, moves M along the
return-weighted sum of them (basic random search, Mania et al. 2018) and keeps the new M only
if it does not do worse. The env: paper-line at the kinematic level for 6 s, one action every
10 ms (`frame_skip=20`). CPU only; about 10-30 s.
"""

from __future__ import annotations

import argparse

import numpy as np

from formation.envs import FormationEnv

# e_l [px], e_phi [rad], v [px/s], w [rad/s], pv, pw, dx, dy [px], dtheta [rad], age [s]
SCALES = np.array([100, 1, 60, 2, 60, 2, 100, 100, 1, 0.1], dtype=np.float64)


def episode_return(env: FormationEnv, m: np.ndarray, seed: int) -> float:
    """The return of one episode of the linear policy `m` from `reset(seed=seed)`."""
    high = env.action_space.high.astype(np.float64)
    obs, _ = env.reset(seed=seed)
    total = 0.0
    while True:
        action = high * np.clip(m @ (obs / SCALES), -1.0, 1.0)
        obs, reward, terminated, truncated, _ = env.step(action)
        total += reward
        if terminated or truncated:
            return total


def search(env: FormationEnv, iterations: int, directions: int, rng: np.random.Generator,
           step: float = 0.05, noise: float = 0.1) -> tuple[np.ndarray, float, float]:
    """(best M, its return, the zero policy's return) after `iterations` of random search."""
    m = np.zeros((2, SCALES.size))
    best = start = episode_return(env, m, 0)
    for i in range(iterations):
        deltas = rng.standard_normal((directions, *m.shape))
        plus = np.array([episode_return(env, m + noise * d, 0) for d in deltas])
        minus = np.array([episode_return(env, m - noise * d, 0) for d in deltas])
        spread = np.concatenate([plus, minus]).std() or 1.0
        trial = m + step / (directions * spread) * np.tensordot(plus - minus, deltas, axes=1)
        value = episode_return(env, trial, 0)
        if value >= best:
            m, best = trial, value
        print(f"iteration {i + 1}: return {best:.1f}")
    return m, best, start


def main() -> int:
    """Parses the options, runs the search, prints the return before and after; exit code 0."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=8)
    parser.add_argument("--directions", type=int, default=6)
    parser.add_argument("--seed", type=int, default=0, help="seed of the perturbations")
    args = parser.parse_args()
    env = FormationEnv("paper-line", duration=6, level="kinematic", frame_skip=20)
    try:
        _, after, before = search(env, args.iterations, args.directions,
                                  np.random.default_rng(args.seed))
    finally:
        env.close()
    print(f"return before: {before:.1f}  after: {after:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
