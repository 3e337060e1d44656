"""Reinforcement-learning environments over formation's simulator.

    import gymnasium, formation.envs
    env = gymnasium.make("formation/Chain10-v0", duration=5)       # one learning follower
    from formation.envs import FormationParallelEnv                # every follower (PettingZoo)

Importing this module registers with gymnasium (entry point `formation.envs:FormationEnv`):

    formation/Chain10-v0        chain-10 (the last robot learns)
    formation/PaperLine-v0      paper-line
    formation/Chain10Lossy-v0   chain-10 with 50 ms latency and 10 % loss on every link

Keyword arguments of `gymnasium.make` go to `FormationEnv` (`duration=` [s], `level=`, ...).
Without importing this module first, use `gymnasium.make("formation.envs:formation/Chain10-v0")`.
The observation, action and reward are documented in `formation.envs._follower`.
`FormationParallelEnv` is imported on first use (it needs pettingzoo; FormationEnv does not).
"""

from __future__ import annotations

from typing import Any

import gymnasium

from .single import FormationEnv

__all__ = ["FormationEnv", "FormationParallelEnv", "ENV_IDS"]

ENV_IDS: dict[str, dict[str, Any]] = {
    "formation/Chain10-v0": {"scenario": "chain-10"},
    "formation/PaperLine-v0": {"scenario": "paper-line"},
    "formation/Chain10Lossy-v0": {"scenario": "chain-10", "latency": "50ms", "loss": 0.1},
}
"""The registered env ids and the keyword arguments each gives `FormationEnv`."""


def _register() -> None:
    """Registers `ENV_IDS` with gymnasium (again importing this module changes nothing)."""
    for env_id, kwargs in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point="formation.envs:FormationEnv",
                               kwargs=dict(kwargs))


def __getattr__(name: str) -> Any:
    """Imports `FormationParallelEnv` (and pettingzoo) on first use."""
    if name == "FormationParallelEnv":
        from .parallel import FormationParallelEnv

        return FormationParallelEnv
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


_register()
