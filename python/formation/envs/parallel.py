"""`FormationParallelEnv`: every follower of a formation is a learning agent (PettingZoo)."""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv

from . import _follower as f
from ._render import Trails


class FormationParallelEnv(ParallelEnv):
    """Every follower `i` is the agent `follower_<i>`, the leader stays on its shipped law.

    Each agent's observation, action and reward are those of `FormationEnv` for its robot
    (`formation.envs._follower`'s docstring). One `step` advances `frame_skip` simulation steps
    holding every action; an agent without an action in `actions` is driven by its shipped law
    for that step. The episode ends for every agent at once: terminated when the run diverged or
    two robots' bodies overlap, truncated at the scenario's last step or after `max_steps` env
    steps; the ended agents are then removed from `agents`. `reset(seed=S)` repeats an episode
    bit for bit (the run's `--seed` is drawn from a generator seeded with S). `overrides` are
    `formation run` options, as for `FormationEnv`.
    """

    metadata = {"name": "formation_parallel_v0", "render_modes": ["rgb_array"],
                "render_fps": 30}

    def __init__(self, scenario: str = "chain-10", *,
                 reward_weights: tuple[float, float, float] = (1.0, 10.0, 0.01),
                 render_mode: str | None = None, max_steps: int | None = None,
                 frame_skip: int = 1, **overrides: Any) -> None:
        f.check_options(render_mode, frame_skip)
        self.scenario, self.overrides = scenario, dict(overrides)
        self.render_mode, self.max_steps, self.frame_skip = render_mode, max_steps, frame_skip
        self._root = Path(tempfile.mkdtemp(prefix="formation-penv-"))
        self._episodes = 0
        self._sim: Any = f.new_sim(scenario, self.overrides, None, self._episode_dir())
        sim = self._sim
        robots = [i for i in range(sim.robots) if sim.parents[i] >= 0]
        self.possible_agents = [f"follower_{i}" for i in robots]
        self._robot = dict(zip(self.possible_agents, robots))
        self._followers = {a: f.Follower(i, f.action_bounds(sim, i), reward_weights)
                           for a, i in self._robot.items()}
        self._obs_spaces = {a: f.observation_space() for a in self.possible_agents}
        self._act_spaces = {a: f.action_space(f.action_bounds(sim, i))
                            for a, i in self._robot.items()}
        self._dt = sim.dt
        self.agents: list[str] = []
        self._trails: Trails | None = None
        self._rng, _ = seeding.np_random()
        self._n, self._k, self._steps = 0, sim.k, sim.steps

    def observation_space(self, agent: str) -> spaces.Box:
        """The agent's observation Box (the same object every call)."""
        return self._obs_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        """The agent's action Box (the same object every call, so seeding it sticks)."""
        return self._act_spaces[agent]

    @property
    def sim(self) -> Any:
        """The current episode's `_core.Sim`."""
        return self._sim

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """Starts an episode; returns (observations, infos), one entry per agent."""
        if seed is not None:
            self._rng, _ = seeding.np_random(seed)
        run_seed = int(self._rng.integers(0, 2**32))
        self._finish_sim()
        self._sim = f.new_sim(self.scenario, self.overrides, run_seed, self._episode_dir())
        self._n, self._k, self._steps = 0, self._sim.k, self._sim.steps
        self.agents = list(self.possible_agents)
        if self.render_mode == "rgb_array":
            self._trails = Trails(self._sim.robots, self._dt, set(self._robot.values()))
            self._trails.record(self._sim, self._k)
        return self._observations(), {a: {"seed": run_seed} for a in self.agents}

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        """Applies `actions` for `frame_skip` steps; (observations, rewards, terminations,
        truncations, infos), one entry per agent alive before the step."""
        sim, live = self._sim, self.agents
        cmds = {a: self._followers[a].command(actions[a]) for a in live if a in actions}
        n = min(self.frame_skip, self._steps - self._k)
        alive = sim.step({self._robot[a]: c for a, c in cmds.items()}, n)
        self._k += n
        self._n += 1
        raw = {a: sim.observation(self._robot[a]) for a in live}
        obs = {a: np.array(f.features(o, self._dt), dtype=np.float32) for a, o in raw.items()}
        rewards = {a: self._followers[a].reward(o, cmds.get(a, (0.0, 0.0)))
                   for a, o in raw.items()}
        term = (not alive and sim.diverged() is not None) or f.overlap(sim)
        trunc = not term and (not alive or (self.max_steps is not None
                                            and self._n >= self.max_steps))
        if self._trails is not None:
            self._trails.record(sim, self._k)
        if term or trunc:
            self.agents = []
        return (obs, rewards, dict.fromkeys(live, term), dict.fromkeys(live, trunc),
                {a: {} for a in live})

    def render(self) -> np.ndarray | None:
        """An (H, W, 3) uint8 frame of the recent trails (`render_mode="rgb_array"`), else None."""
        return None if self._trails is None else self._trails.frame()

    def state(self) -> np.ndarray:
        """Every robot's true state at the current step, an (N, 7) float64 array: x, y [px],
        theta [rad], v [px/s], w [rad/s], a_v [px/s^2], a_w [rad/s^2]."""
        return np.frombuffer(self._sim.states_bytes(), dtype="<f8").reshape(-1, 7).copy()

    def close(self) -> None:
        """Ends the current run and removes the temporary run folders."""
        self._finish_sim()
        shutil.rmtree(self._root, ignore_errors=True)

    def _observations(self) -> dict[str, np.ndarray]:
        """Every live agent's observation at the current step."""
        sim, dt = self._sim, self._dt
        return {a: np.array(f.features(sim.observation(self._robot[a]), dt), dtype=np.float32)
                for a in self.agents}

    def _episode_dir(self) -> str:
        """A fresh run folder for the next episode."""
        self._episodes += 1
        return str(self._root / f"episode-{self._episodes}")

    def _finish_sim(self) -> None:
        """Finishes the current run, if any, and removes its folder."""
        sim, self._sim = getattr(self, "_sim", None), None
        if sim is not None:
            sim.finish()
            f.remove_run_folder(sim.folder, self._root)
