"""`FormationEnv`: one learning follower in a formation, the other robots on their shipped laws."""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np

from . import _follower as f
from ._render import Trails


class FormationEnv(gymnasium.Env):
    """One follower (`robot`, default the last robot) learns to keep its slot.

    Observation, action and reward: `formation.envs._follower`'s docstring (10 float32
    observations: e_l [px], e_phi [rad], v [px/s], w [rad/s], parent's received v, w, the
    received parent's dx, dy [px] and dtheta [rad] in the robot's frame, age [s]; action
    (v, w) at the kinematic level, (tau_l, tau_a) at the dynamic level).

    One `step` advances `frame_skip` simulation steps of `dt` (the scenario's, 0.5 ms in the
    shipped ones) holding the action. `terminated`: the run diverged or two robots' bodies
    overlap. `truncated`: the scenario's last step (set it with `duration=` [s]) or `max_steps`
    env steps. `reset(seed=S)` repeats an episode bit for bit, network draws included: the run's
    `--seed` is drawn from `self.np_random`. `overrides` are `formation run` options
    (`duration=5`, `latency="50ms"`, `loss=0.1`, `level="kinematic"`, ...); the env adds
    `log_every=1000` unless given. Each episode's run folder is in a temporary folder that
    `close()` removes.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, scenario: str = "chain-10", robot: int | None = None, *,
                 reward_weights: tuple[float, float, float] = (1.0, 10.0, 0.01),
                 render_mode: str | None = None, max_steps: int | None = None,
                 frame_skip: int = 1, **overrides: Any) -> None:
        f.check_options(render_mode, frame_skip)
        self.scenario, self.overrides = scenario, dict(overrides)
        self.render_mode, self.max_steps, self.frame_skip = render_mode, max_steps, frame_skip
        self._root = Path(tempfile.mkdtemp(prefix="formation-env-"))
        self._episodes = 0
        try:
            self._sim: Any = f.new_sim(scenario, self.overrides, None, self._episode_dir())
            self.robot = f.check_follower(self._sim,
                                          self._sim.robots - 1 if robot is None else robot)
        except BaseException:
            self.close()
            raise
        self._dt = self._sim.dt
        self._follower = f.Follower(self.robot, f.action_bounds(self._sim, self.robot),
                                    reward_weights)
        self.observation_space = f.observation_space()
        self.action_space = f.action_space(f.action_bounds(self._sim, self.robot))
        self._commands: dict[int, tuple[float, float]] = {}
        self._trails: Trails | None = None
        self._n, self._k, self._steps = 0, self._sim.k, self._sim.steps

    @property
    def sim(self) -> Any:
        """The current episode's `_core.Sim` (states, slots, min_distance, ...)."""
        return self._sim

    @property
    def slot(self) -> tuple[float, float]:
        """The learning robot's current slot (l_d [px], phi_d [rad])."""
        return tuple(self._sim.slots[self.robot])

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Starts an episode from the scenario's initial state; returns (observation, {"seed"})."""
        super().reset(seed=seed)
        run_seed = int(self.np_random.integers(0, 2**32))
        self._finish_sim()
        self._sim = f.new_sim(self.scenario, self.overrides, run_seed, self._episode_dir())
        self._n, self._k, self._steps = 0, self._sim.k, self._sim.steps
        if self.render_mode == "rgb_array":
            self._trails = Trails(self._sim.robots, self._dt, {self.robot})
            self._trails.record(self._sim, self._k)
        o = self._sim.observation(self.robot)
        return np.array(f.features(o, self._dt), dtype=np.float32), {"seed": run_seed}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Applies `action` for `frame_skip` steps; (obs, reward, terminated, truncated, {})."""
        sim, fol = self._sim, self._follower
        cmd = fol.command(action)
        self._commands[fol.robot] = cmd
        n = min(self.frame_skip, self._steps - self._k)
        alive = sim.step(self._commands, n)
        self._k += n
        self._n += 1
        o = sim.observation(fol.robot)
        terminated = (not alive and sim.diverged() is not None) or f.overlap(sim)
        truncated = not terminated and (
            not alive or (self.max_steps is not None and self._n >= self.max_steps))
        if self._trails is not None:
            self._trails.record(sim, self._k)
        return (np.array(f.features(o, self._dt), dtype=np.float32), fol.reward(o, cmd),
                terminated, truncated, {})

    def render(self) -> np.ndarray | None:
        """An (H, W, 3) uint8 frame of the recent trails (`render_mode="rgb_array"`), else None."""
        if self._trails is None:
            return None
        return self._trails.frame()

    def close(self) -> None:
        """Ends the current run and removes the temporary run folders."""
        self._finish_sim()
        shutil.rmtree(self._root, ignore_errors=True)

    def _episode_dir(self) -> str:
        """A fresh run folder for the next episode (the previous one is removed on finishing)."""
        self._episodes += 1
        return str(self._root / f"episode-{self._episodes}")

    def _finish_sim(self) -> None:
        """Finishes the current run, if any, and removes its folder."""
        sim, self._sim = getattr(self, "_sim", None), None
        if sim is not None:
            sim.finish()
            f.remove_run_folder(sim.folder, self._root)
