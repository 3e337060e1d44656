"""Loading the Rust core and turning Python arguments into `formation run` command-line words.

Nothing here imports numpy, so `python -m formation` stays fast.
"""

from __future__ import annotations

import numbers
import os
import sys
from collections.abc import Mapping
from types import ModuleType

_BUILD_HINT = (
    "formation's Rust extension (formation._core) is not built: install the package with "
    "`pip install ./python` or, in a checkout, `cd python && maturin develop --release`"
)


def load_core() -> ModuleType:
    """The extension module `formation._core`; if absent, an ImportError saying how to build it."""
    try:
        from . import _core
    except ImportError as e:
        raise ImportError(f"{_BUILD_HINT} ({e})") from e
    # A multi-process run started from Python starts its plant and agent processes as
    # `python -m formation __plant` / `__agent` with this interpreter (the orchestrator reads it).
    os.environ.setdefault("FORMATION_PYTHON", sys.executable)
    return _core


def scenario_args(scenario: str | os.PathLike) -> tuple[str, str | None]:
    """(the scenario word of the command line, the TOML text or None) for `scenario`.

    A `Path` (any `os.PathLike`) is a file; a str with a newline, or starting with `[`, is the
    TOML itself (labelled `<string>` in error messages); any other str is a shipped name or a path.
    """
    if isinstance(scenario, os.PathLike):
        return os.fspath(scenario), None
    if not isinstance(scenario, str):
        raise TypeError(f"scenario must be a str or a path, not {type(scenario).__name__}")
    if "\n" in scenario or scenario.lstrip().startswith("["):
        return "<string>", scenario
    return scenario, None


def option_words(overrides: Mapping[str, object]) -> list[str]:
    """The command-line words of keyword overrides, in their order.

    `log_every=10` gives `--log-every 10`; True is a flag (`reorder=True` gives `--reorder`);
    False and None are left out; a list or tuple repeats the option once per item; a float is
    written with `repr` (exact); a path is its string.
    """
    words: list[str] = []
    for key, value in overrides.items():
        flag = "--" + key.replace("_", "-")
        if value is None or value is False:
            continue
        if value is True:
            words.append(flag)
            continue
        items = value if isinstance(value, (list, tuple)) else [value]
        for item in items:
            words += [flag, _word(item)]
    return words


def _word(value: object) -> str:
    """One option value as the command line reads it."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, numbers.Integral):
        return str(int(value))
    if isinstance(value, numbers.Real):
        return repr(float(value))
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    return str(value)


def command_args(scenario: str | os.PathLike, flags: list[str],
                 overrides: Mapping[str, object]) -> tuple[list[str], str | None]:
    """(args, scenario_text) for `_core.run` and `_core.Sim`: scenario word, `flags`, overrides."""
    word, text = scenario_args(scenario)
    return [word, *flags, *option_words(overrides)], text
