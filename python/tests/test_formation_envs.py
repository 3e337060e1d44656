"""The gymnasium and PettingZoo envs of `formation.envs` (needs the built extension)."""

from __future__ import annotations

import math

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test, parallel_seed_test

from formation.envs import FormationEnv, FormationParallelEnv


def proportional(obs: np.ndarray, slot: tuple[float, float]) -> np.ndarray:
    """Kinematic slot tracking: drive to the point l_d (cos, sin)(parent heading + phi_d) off the
    received parent, as a unicycle tracks a moving reference point.

    (tx, ty) is that point in the robot's frame [px]. v = pv cos(dtheta) + kx tx,
    w = pw + ky ty + kth sin(dtheta). Linearised about the slot behind a parent driving
    straight at v_r (ty' = v_r dtheta, dtheta' = -ky ty - kth dtheta) the characteristic
    polynomial is s^2 + kth s + ky v_r; with v_r = 5 px/s (paper-line's leader), kth = 2 /s,
    ky = 0.2 rad/(s px) it is (s + 1)^2, and tx decays at kx = 1 /s: every error halves in
    under 2 s once the robot is near its slot.
    """
    e_l, e_phi, v, w, pv, pw, dx, dy, dth, age = (float(x) for x in obs)
    l_d, phi_d = slot
    tx, ty = dx + l_d * math.cos(dth + phi_d), dy + l_d * math.sin(dth + phi_d)
    return np.array([pv * math.cos(dth) + 1.0 * tx, pw + 0.2 * ty + 2.0 * math.sin(dth)],
                    dtype=np.float32)


def episode(env: FormationEnv, policy, seed: int = 0) -> tuple[list[np.ndarray], float, bool]:
    """Runs one episode; (observations, return, terminated)."""
    obs, _ = env.reset(seed=seed)
    seen, total = [obs], 0.0
    while True:
        obs, reward, terminated, truncated, _ = env.step(policy(obs))
        seen.append(obs)
        total += reward
        if terminated or truncated:
            return seen, total, terminated


def test_the_env_passes_gymnasiums_checker():
    env = FormationEnv("chain-10", duration=1)
    try:
        check_env(env.unwrapped, skip_render_check=True)
        assert env.observation_space.shape == (10,)
        assert env.action_space.shape == (2,) and env.robot == 9
    finally:
        env.close()


def test_the_registered_env_makes_resets_and_steps():
    env = gymnasium.make("formation/Chain10-v0", duration=1)
    try:
        obs, info = env.reset(seed=1)
        assert obs.shape == (10,) and "seed" in info
        obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        assert np.isfinite(reward) and not terminated and not truncated
    finally:
        env.close()
    for env_id in ("formation/PaperLine-v0", "formation/Chain10Lossy-v0"):
        assert env_id in gymnasium.registry


def test_the_observation_is_documented_order_of_the_cores_tuple():
    env = FormationEnv("paper-line", duration=0.1)
    try:
        obs, _ = env.reset(seed=0)
        x, y, th, v, w, px, py, pth, pv, pw, age, e_l, e_phi, l_d, phi_d = env.sim.observation(2)
        dx = math.cos(th) * (px - x) + math.sin(th) * (py - y)
        dy = -math.sin(th) * (px - x) + math.cos(th) * (py - y)
        want = [e_l, e_phi, v, w, pv, pw, dx, dy, math.remainder(pth - th, 2 * math.pi),
                age * env.sim.dt]
        np.testing.assert_allclose(obs, np.array(want, dtype=np.float32), rtol=1e-6, atol=1e-4)
        assert env.slot == (100.0, pytest.approx(1.5 * math.pi))
    finally:
        env.close()


def test_a_random_policy_runs_an_episode_to_its_end():
    env = FormationEnv("paper-line", duration=1, frame_skip=10)
    try:
        env.action_space.seed(0)
        seen, total, terminated = episode(env, lambda obs: env.action_space.sample())
        assert not terminated and len(seen) == 1 + 2000 // 10
        assert math.isfinite(total) and total < 0
    finally:
        env.close()


def test_a_proportional_policy_keeps_its_slot_and_doing_nothing_does_not():
    # Kinematic paper-line for 15 s: robot 2 starts 360 px from its slot and reaches it in
    # about 7 s at the 60 px/s bound, leaving 8 s of exponential decay at rate 1 /s (see
    # `proportional`): e^-8 of tens of px is far below the 2 px bound (2 % of l_d).
    kw = {"duration": 15, "level": "kinematic", "frame_skip": 10}
    env = FormationEnv("paper-line", **kw)
    try:
        seen, tracked, terminated = episode(env, lambda obs: proportional(obs, env.slot))
        assert not terminated and abs(seen[-1][0]) < 2.0 and abs(seen[-1][1]) < 0.05
        seen, idle, _ = episode(env, lambda obs: np.zeros(2, dtype=np.float32))
        assert abs(seen[-1][0]) > 100.0 and idle < tracked
    finally:
        env.close()


def test_reset_with_a_seed_repeats_an_episode_bit_for_bit():
    env = FormationEnv("chain-10", duration=0.25, latency="5ms", jitter="2ms", loss=0.3)
    try:
        runs = []
        for seed in (3, 3, 4):
            env.action_space.seed(7)
            runs.append(np.array(episode(env, lambda obs: env.action_space.sample(), seed)[0]))
        assert runs[0].tobytes() == runs[1].tobytes()
        assert runs[0].tobytes() != runs[2].tobytes()
    finally:
        env.close()


def test_render_gives_an_rgb_frame():
    env = FormationEnv("paper-line", duration=0.5, render_mode="rgb_array", frame_skip=20)
    try:
        env.reset(seed=0)
        for _ in range(20):
            env.step(env.action_space.sample())
        frame = env.render()
        assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
        assert frame.min() < 128  # something was drawn on the white figure
    finally:
        env.close()


def test_the_parallel_env_passes_pettingzoos_api_test():
    env = FormationParallelEnv("paper-line", duration=0.2, render_mode="rgb_array")
    try:
        assert env.possible_agents == ["follower_1", "follower_2"]
        parallel_api_test(env, num_cycles=100)
        assert env.render().dtype == np.uint8
    finally:
        env.close()


def test_the_parallel_env_is_deterministic_per_seed():
    parallel_seed_test(lambda: FormationParallelEnv("chain-10", duration=1, loss=0.1))


def test_the_parallel_env_ends_every_agent_at_the_last_step():
    env = FormationParallelEnv("paper-line", duration=0.05, frame_skip=25)
    try:
        obs, _ = env.reset(seed=0)
        for _ in range(4):
            obs, rewards, term, trunc, _ = env.step(
                {a: env.action_space(a).sample() for a in env.agents})
        assert trunc == {"follower_1": True, "follower_2": True} and not any(term.values())
        assert env.agents == []
    finally:
        env.close()
