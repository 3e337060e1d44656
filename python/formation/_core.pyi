"""formation's Rust core (PyO3): whole runs, the command line, and a stepped in-process Sim.

Errors raised are the classes of `formation.errors`: ScenarioError, UsageError, RunError,
Diverged. Units: px, s, rad, kg.
"""

def run(args: list[str], scenario_text: str | None) -> str:
    """Runs `formation run` with `args` (the words after `run`, the scenario first) and returns
    the run folder. With `scenario_text`, that TOML is the scenario and `args[0]` its label
    (`"<string>"`). Releases the GIL while running; Ctrl-C stops the run cleanly, then raises
    KeyboardInterrupt."""

def cli_main(argv: list[str]) -> int:
    """The whole `formation` command line (`argv[0]` is the program name); the exit code."""

class Sim:
    """An in-process simulation stepped from Python; `args` as for `run` (scenario, `--out`,
    overrides, `--log-every`, `--no-plots`)."""

    robots: int
    """Number of robots, leader included."""
    steps: int
    """The run's last step index; steps 0..=steps are logged."""
    dt: float
    """The step [s]."""
    level: str
    """"kinematic" or "dynamic"."""
    k: int
    """The current step: the states are those of step k, not yet stepped."""
    done: bool
    """True once step `steps` was reached or the run diverged."""
    folder: str
    """The run folder."""
    parents: list[int]
    """Every robot's parent; -1 for the leader."""
    slots: list[tuple[float, float]]
    """Every robot's current slot (l_d [px], phi_d [rad]); (0, 0) for the leader."""
    half_tracks: list[float]
    """Body radius, half the wheel track, of every robot [px]."""
    v_max: float | None
    """Linear velocity saturation [px/s], None without one."""
    w_max: float | None
    """Angular velocity saturation [rad/s], None without one."""
    masses: list[float]
    """True masses [kg]."""
    inertias: list[float]
    """True moments of inertia [kg px^2]."""

    def __init__(self, args: list[str], scenario_text: str | None) -> None: ...
    def states_bytes(self) -> bytes:
        """Every robot's state at step k: N records of 7 little-endian f64, x [px], y [px],
        theta [rad], v [px/s], w [rad/s], a_v [px/s^2], a_w [rad/s^2]."""
    def observation(self, robot: int) -> tuple[float, ...]:
        """15 floats (x, y, theta, v, w, px, py, ptheta, pv, pw, age, e_l, e_phi, l_d, phi_d):
        own true state at step k; the parent's state as received over the link (held or
        predicted); its age [steps]; e_l = l_d - l [px], e_phi = wrap(phi_d - phi) [rad] from
        the received state; the current slot. Zeros for the leader's parent fields, age, errors."""
    def step(self, commands: dict[int, tuple[float, float]] | None = None,
             steps: int = 1) -> bool:
        """Advances `steps` steps, the robots in `commands` driven by their pair ((v [px/s],
        w [rad/s]) kinematic, (tau_l, tau_a) dynamic), the others by their shipped laws;
        returns `not done`. RuntimeError when stepping past the end."""
    def min_distance(self) -> tuple[float, int, int]:
        """(smallest centre distance minus the two half tracks [px], negative = overlap; the two
        robots) at step k."""
    def diverged(self) -> tuple[int, int, str] | None:
        """(robot, step, quantity) if the run diverged, else None."""
    def log_bytes(self) -> bytes:
        """The whole log.bin image so far (docs/log-format.md): magic, header and the records
        logged so far (every `--log-every`-th step, the last, a diverged one)."""
    def finish(self) -> str:
        """Ends the run (summary.json, figures unless `--no-plots`); returns the folder.
        Idempotent."""
    def summary_json(self) -> str:
        """The summary of the steps so far, as summary.json's text; finishes nothing."""
