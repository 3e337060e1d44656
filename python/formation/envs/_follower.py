"""What one learning follower sees, may do and earns: shared by the gymnasium and PettingZoo envs.

Observation (10 values, float32), from `_core.Sim.observation(robot)` at the current step:

    0 e_l      l_d - l, the separation error from the received parent state [px]
    1 e_phi    wrap(phi_d - phi), the bearing error [rad]
    2 v, 3 w   own velocities [px/s], [rad/s]
    4 pv, 5 pw the parent's velocities as received [px/s], [rad/s]
    6 dx, 7 dy the received parent's position in the robot's frame (x ahead, y to the left) [px]
    8 dtheta   wrap(parent heading - own heading) [rad]
    9 age      age of the received parent state [s]

Action (2 values, float32 Box, clipped to it):
    kinematic level: (v [px/s], w [rad/s]) within (+-v_max, +-w_max), the scenario's saturation,
    or +-60 px/s, +-2 rad/s if it has none;
    dynamic level: (tau_l [kg px/s^2], tau_a [kg px^2/s^2]) within +-(20 m v_max, 20 I w_max),
    the force and torque that reach full speed from rest in 0.05 s (m, I the robot's true mass
    and inertia).

Reward per step: -(w_l e_l^2 / l_d^2 + w_phi e_phi^2 + w_u ((a_0 / A_0)^2 + (a_1 / A_1)^2)),
with (w_l, w_phi, w_u) = reward_weights and A the action bounds; every term is dimensionless.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

from .._args import command_args, load_core

V_MAX_DEFAULT = 60.0  # action bound without a [saturation] v_max [px/s]
W_MAX_DEFAULT = 2.0  # action bound without a [saturation] w_max [rad/s]
RISE_TIME = 0.05  # dynamic-level bounds: full speed from rest in this long [s]
OBS_SIZE = 10
ENV_DEFAULTS: dict[str, Any] = {"log_every": 1000}
"""Overrides an env passes unless given: a log record every 1,000 steps (the metrics still use
every step) keeps an episode's disk writes small."""

_TAU = 2.0 * math.pi


def new_sim(scenario: Any, overrides: dict[str, Any], seed: int | None, out: str) -> Any:
    """A fresh `_core.Sim` of `scenario` with the env defaults, `overrides`, `seed`, no plots."""
    opts = {**ENV_DEFAULTS, **overrides}
    if seed is not None:
        opts["seed"] = seed
    args, text = command_args(scenario, ["--out", out, "--no-plots"], opts)
    return load_core().Sim(args, text)


def action_bounds(sim: Any, robot: int) -> tuple[float, float]:
    """The bounds (A_0, A_1) of robot `robot`'s action at the sim's level (module docstring)."""
    v_max = V_MAX_DEFAULT if sim.v_max is None else float(sim.v_max)
    w_max = W_MAX_DEFAULT if sim.w_max is None else float(sim.w_max)
    if sim.level == "kinematic":
        return v_max, w_max
    return (sim.masses[robot] * v_max / RISE_TIME, sim.inertias[robot] * w_max / RISE_TIME)


def observation_space() -> spaces.Box:
    """The Box of the observation (module docstring): 10 unbounded float32 values."""
    return spaces.Box(-np.inf, np.inf, shape=(OBS_SIZE,), dtype=np.float32)


def action_space(bounds: tuple[float, float]) -> spaces.Box:
    """The Box of the action, symmetric within `bounds`."""
    high = np.array(bounds, dtype=np.float32)
    return spaces.Box(-high, high, dtype=np.float32)


def features(o: tuple, dt: float) -> tuple:
    """The observation's 10 values (module docstring) from an `_core.Sim.observation` tuple."""
    x, y, th, v, w, px, py, pth, pv, pw, age, e_l, e_phi = o[:13]
    c, s = math.cos(th), math.sin(th)
    rx, ry = px - x, py - y
    return (e_l, e_phi, v, w, pv, pw, c * rx + s * ry, c * ry - s * rx,
            math.remainder(pth - th, _TAU), age * dt)


class Follower:
    """One learning follower: its robot id, action bounds, reward weights; fast per step."""

    __slots__ = ("robot", "low0", "high0", "low1", "high1", "w_l", "w_phi", "w_u0", "w_u1")

    def __init__(self, robot: int, bounds: tuple[float, float],
                 weights: tuple[float, float, float]) -> None:
        self.robot = robot
        self.high0, self.high1 = float(bounds[0]), float(bounds[1])
        self.low0, self.low1 = -self.high0, -self.high1
        self.w_l, self.w_phi, w_u = (float(x) for x in weights)
        self.w_u0, self.w_u1 = w_u / (self.high0 * self.high0), w_u / (self.high1 * self.high1)

    def command(self, action: Any) -> tuple[float, float]:
        """The action as a clipped (a_0, a_1) pair of floats."""
        a0, a1 = float(action[0]), float(action[1])
        a0 = self.low0 if a0 < self.low0 else self.high0 if a0 > self.high0 else a0
        a1 = self.low1 if a1 < self.low1 else self.high1 if a1 > self.high1 else a1
        return a0, a1

    def reward(self, o: tuple, cmd: tuple[float, float]) -> float:
        """The reward (module docstring) of observation tuple `o` after command `cmd`."""
        e_l, e_phi, l_d = o[11], o[12], o[13]
        a0, a1 = cmd
        return -(self.w_l * e_l * e_l / (l_d * l_d) + self.w_phi * e_phi * e_phi
                 + self.w_u0 * a0 * a0 + self.w_u1 * a1 * a1)


def check_options(render_mode: str | None, frame_skip: int) -> None:
    """ValueError for a render mode other than None or "rgb_array", or a frame_skip below 1."""
    if render_mode not in (None, "rgb_array"):
        raise ValueError(f"render_mode {render_mode!r}: only 'rgb_array' or None")
    if frame_skip < 1:
        raise ValueError(f"frame_skip {frame_skip}: at least 1")


def check_follower(sim: Any, robot: int) -> int:
    """`robot` (negative counts from the end) if it is a follower of `sim`; ValueError if not."""
    if robot < 0:
        robot += sim.robots
    if not 0 <= robot < sim.robots:
        raise ValueError(f"robot {robot} is not one of the {sim.robots} robots")
    if sim.parents[robot] < 0:
        raise ValueError(f"robot {robot} is the leader; a learning robot must be a follower")
    return robot


def overlap(sim: Any) -> bool:
    """True when two robots' bodies overlap at the sim's current step."""
    return sim.min_distance()[0] < 0.0


def remove_run_folder(folder: str, root: Path) -> None:
    """Removes an episode's run `folder` if it lies inside the env's temporary `root`."""
    path = Path(folder).resolve()
    if path.is_relative_to(root.resolve()):
        shutil.rmtree(path, ignore_errors=True)
