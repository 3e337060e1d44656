"""formation: leader-follower formation control of differential-drive robots, from Python.

    import formation
    r = formation.run("paper-line", duration=20, latency="50ms")   # a whole run -> Run
    r.summary["followers"][0]["rms_err_l"]                         # [px]
    r.log["robots"]["x"][:, 1]                                     # robot 1's x per step [px]

    with formation.Sim("chain-10", out="runs/py", duration=5, level="kinematic") as sim:
        while sim.step({9: (5.0, 0.0)}):                           # drive robot 9 at 5 px/s
            o = sim.observation(9)                                 # dict: e_l [px], e_phi, ...

    import formation.envs                                          # gymnasium / PettingZoo envs
    env = gymnasium.make("formation/Chain10-v0", duration=5)

Units are the simulator's: px, s, rad, kg (docs/run-folder.md, docs/log-format.md). The
numerical work runs in the Rust extension `formation._core`; this package imports numpy and
the extension only when a function needs them, so `python -m formation` starts fast.
"""

from __future__ import annotations

import sys
from typing import Any

from ._run import Run, run
from ._sim import Sim
from .errors import Diverged, FormationError, RunError, ScenarioError, UsageError

__version__ = "0.1.0"

__all__ = [
    "Diverged",
    "FormationError",
    "Run",
    "RunError",
    "ScenarioError",
    "Sim",
    "UsageError",
    "__version__",
    "cli_main",
    "run",
]


def cli_main(argv: list[str] | None = None) -> int:
    """Runs the `formation` command line with `argv` (without the program name; default
    `sys.argv[1:]`) and returns its exit code (0 ok, 1 failed run, 2 bad input, 3 diverged)."""
    from ._args import load_core

    return load_core().cli_main(["formation", *(sys.argv[1:] if argv is None else argv)])


def __getattr__(name: str) -> Any:
    """Imports the submodules `log` (numpy) and `envs` (gymnasium) on first use."""
    if name in ("log", "envs"):
        import importlib

        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


if "gymnasium" in sys.modules:
    # Registering the envs costs little once gymnasium (and numpy) are loaded anyway.
    try:
        from . import envs as _envs  # noqa: F401
    except ImportError:
        pass
