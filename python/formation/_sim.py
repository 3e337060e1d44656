"""`formation.Sim`: a simulation stepped from Python, one step or many at a time."""

from __future__ import annotations

import json
import os
from typing import TYPE_CHECKING, Any

from ._args import command_args, load_core
from ._run import Run

if TYPE_CHECKING:
    import numpy as np

STATE_FIELDS = ("x", "y", "theta", "v", "w", "a_v", "a_w")
"""The fields of `Sim.states` (7 little-endian f64): [px], [px], [rad], [px/s], [rad/s],
[px/s^2], [rad/s^2]."""

OBSERVATION_FIELDS = ("x", "y", "theta", "v", "w",
                      "parent_x", "parent_y", "parent_theta", "parent_v", "parent_w",
                      "age", "e_l", "e_phi", "l_d", "phi_d")
"""The keys of `Sim.observation`, in the order of `_core.Sim.observation`'s tuple."""


def state_dtype() -> np.dtype:
    """The structured dtype of one robot's state (`STATE_FIELDS`, all `<f8`)."""
    import numpy as np

    return np.dtype([(name, "<f8") for name in STATE_FIELDS])


class Sim:
    """A simulation in this process that Python steps and may drive, robot by robot.

    `Sim(scenario, out=..., **overrides)` takes what `formation.run` takes (always in-process;
    `plots=False` by default). Each `step` either runs the shipped controllers or, for the robots
    in `commands`, applies Python's commands; `close()` writes summary.json (and the figures when
    `plots=True`) and returns the `Run`. Use it as a context manager to close it.

    `sim.core` is the `_core.Sim` underneath, for loops that need its tuples without dicts.
    """

    def __init__(self, scenario: str | os.PathLike = "paper-line", *,
                 out: str | os.PathLike | None = None, plots: bool = False,
                 **overrides: Any) -> None:
        flags = [] if out is None else ["--out", os.fspath(out)]
        if not plots:
            flags.append("--no-plots")
        args, text = command_args(scenario, flags, overrides)
        self.core = load_core().Sim(args, text)
        """The extension's `_core.Sim` (the fast path: tuples, no dicts)."""

    def __repr__(self) -> str:
        return f"Sim({self.folder!r}, k={self.k}/{self.steps}, robots={self.robots})"

    def __enter__(self) -> Sim:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        core = self.__dict__.get("core")
        if core is not None:
            try:
                core.finish()
            except Exception:  # noqa: BLE001 - nothing can be raised from a finaliser
                pass

    @property
    def robots(self) -> int:
        """The number of robots, leader included (robot ids 0..robots-1)."""
        return self.core.robots

    @property
    def steps(self) -> int:
        """The run's last step index: steps 0..=steps are simulated."""
        return self.core.steps

    @property
    def dt(self) -> float:
        """The step [s]."""
        return self.core.dt

    @property
    def k(self) -> int:
        """The current step: the states are those of step k, not yet stepped."""
        return self.core.k

    @property
    def t(self) -> float:
        """The current time k * dt [s]."""
        return self.core.k * self.core.dt

    @property
    def done(self) -> bool:
        """True once the last step was reached or the run diverged."""
        return self.core.done

    @property
    def level(self) -> str:
        """"kinematic" (commands are (v [px/s], w [rad/s])) or "dynamic" (torques)."""
        return self.core.level

    @property
    def parents(self) -> list[int]:
        """Every robot's parent id; -1 for the leader."""
        return self.core.parents

    @property
    def slots(self) -> list[tuple[float, float]]:
        """Every robot's current slot (l_d [px], phi_d [rad]); (0, 0) for the leader."""
        return self.core.slots

    @property
    def half_tracks(self) -> list[float]:
        """Every robot's body radius, half its wheel track [px]."""
        return self.core.half_tracks

    @property
    def v_max(self) -> float | None:
        """The linear velocity saturation [px/s], None without one."""
        return self.core.v_max

    @property
    def w_max(self) -> float | None:
        """The angular velocity saturation [rad/s], None without one."""
        return self.core.w_max

    @property
    def masses(self) -> list[float]:
        """Every robot's true mass [kg]."""
        return self.core.masses

    @property
    def inertias(self) -> list[float]:
        """Every robot's true moment of inertia [kg px^2]."""
        return self.core.inertias

    @property
    def folder(self) -> str:
        """The run folder."""
        return self.core.folder

    @property
    def states(self) -> np.ndarray:
        """Every robot's true state at step k: a structured array copy, fields `STATE_FIELDS`."""
        import numpy as np

        return np.frombuffer(self.core.states_bytes(), dtype=state_dtype()).copy()

    def observation(self, robot: int) -> dict[str, float]:
        """What robot `robot`'s controller sees at step k, keyed by `OBSERVATION_FIELDS`.

        Its own true state (x, y [px], theta [rad], v [px/s], w [rad/s]); its parent's state as
        received over its link (`parent_*`, held or predicted per the stale policy); the age of
        that message [steps]; e_l = l_d - l [px] and e_phi = wrap(phi_d - phi) [rad] from the
        received state; the current slot l_d [px], phi_d [rad]. Zeros for the leader's parent
        fields, age and errors. The tuple without names: `sim.core.observation(robot)`.
        """
        return dict(zip(OBSERVATION_FIELDS, self.core.observation(robot)))

    def step(self, commands: dict[int, tuple[float, float]] | None = None, steps: int = 1) -> bool:
        """Advances `steps` steps; returns False once the run is done.

        Each robot in `commands` is driven by its pair at every one of those steps instead of
        its shipped controller: (v [px/s], w [rad/s]) at the kinematic level, (tau_l [kg px/s^2],
        tau_a [kg px^2/s^2]) at the dynamic level. Raises RuntimeError past the last step.
        """
        return self.core.step(commands, steps)

    def min_distance(self) -> tuple[float, int, int]:
        """(the smallest gap between two robots' bodies at step k [px], negative if they overlap;
        the two robots)."""
        return self.core.min_distance()

    def diverged(self) -> tuple[int, int, str] | None:
        """(robot, step, quantity) if the run diverged, else None."""
        return self.core.diverged()

    def log(self) -> np.ndarray:
        """The records logged so far: a read-only structured array, the dtype of `Run.log`."""
        from .log import records_from_image

        # log_bytes() is the whole log.bin image so far: magic, header, records.
        return records_from_image(self.core.log_bytes())[1]

    def log_header(self) -> dict[str, Any]:
        """The log's JSON header, parsed (as in log.bin)."""
        from .log import records_from_image

        return records_from_image(self.core.log_bytes())[0]

    def summary(self) -> dict[str, Any]:
        """The summary of the steps so far (summary.json's fields); finishes nothing."""
        return json.loads(self.core.summary_json())

    def close(self) -> Run:
        """Ends the run (summary.json, figures if `plots`) and returns its `Run`; idempotent."""
        return Run(self.core.finish())
