"""`formation.run` and the finished run it returns (`Run`)."""

from __future__ import annotations

import json
import os
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ._args import command_args, load_core
from .errors import RunError

if TYPE_CHECKING:
    import numpy as np
    import pandas

    from .log import Log


class Run:
    """A run folder: its summary, its log as numpy, its exports and figures.

    `Run(folder)` opens any run folder, including one written by the command line.
    """

    def __init__(self, folder: str | os.PathLike) -> None:
        self.folder: Path = Path(folder)
        """The run folder (scenario.toml, log.bin, summary.json, figures)."""

    def __repr__(self) -> str:
        return f"Run({str(self.folder)!r})"

    @cached_property
    def summary(self) -> dict[str, Any]:
        """summary.json as a dict (loaded on first use; docs/run-folder.md lists its fields)."""
        with open(self.folder / "summary.json", encoding="utf-8") as f:
            return json.load(f)

    @cached_property
    def opened_log(self) -> Log:
        """log.bin opened by `formation.log.open_log`: header, records and how the log ends."""
        from .log import open_log

        return open_log(self.folder)

    @property
    def log(self) -> np.ndarray:
        """log.bin's complete records, a read-only numpy structured memmap, one per logged step.

        `run.log["robots"]["x"][:, 1]` is robot 1's x at every logged step [px]; the fields and
        their units are in docs/log-format.md.
        """
        return self.opened_log.records

    @property
    def header(self) -> dict[str, Any]:
        """log.bin's JSON header (scenario, dt [s], steps, robots, parents, slots, layout)."""
        return self.opened_log.header

    def to_pandas(self) -> pandas.DataFrame:
        """log.parquet as a DataFrame, one row per (logged step, robot), made by `formation export`
        first if missing (columns and units: docs/log-format.md)."""
        import pandas

        parquet = self.folder / "log.parquet"
        if not parquet.exists():
            argv = ["formation", "export", str(self.folder), "--format", "parquet"]
            code = load_core().cli_main(argv)
            if code != 0:
                raise RunError(f"formation export {self.folder} --format parquet exited {code}",
                               str(self.folder))
        return pandas.read_parquet(parquet)

    def figures(self) -> list[Path]:
        """The folder's figures (.png and .svg), sorted by name."""
        return sorted(p for p in self.folder.iterdir() if p.suffix in (".png", ".svg"))


def run(scenario: str | os.PathLike = "paper-line", *, multi_process: bool = False,
        out: str | os.PathLike | None = None, quiet: bool = True, plots: bool = True,
        **overrides: Any) -> Run:
    """Runs a scenario to its end, as `formation run`, and returns its folder as a `Run`.

    `scenario`: a shipped name (`formation scenarios`), a path to a TOML file (str or Path), or
    the TOML text itself (a str with a newline or starting with `[`).
    `multi_process`: run the plant and one agent process per robot (default: all in this
    process, `--in-process`; the two give the same log bytes).
    `out`: the run folder (default `runs/<scenario name>`; an earlier run's folder is refused
    unless `overwrite=True`). `quiet`: no progress bar or table. `plots`: write the figures.
    `overrides`: any `formation run` option, underscores for dashes, e.g. `duration=20` [s],
    `dt=0.001` [s], `latency="50ms"`, `loss=0.1`, `seed=3`, `level="kinematic"`,
    `log_every=10`, `reorder=True` (a flag), `event=["t=20s link=3 outage=true", ...]`
    (repeated).

    Raises `ScenarioError`, `UsageError`, `RunError` or `Diverged` (formation.errors); Ctrl-C
    stops the run cleanly, then raises KeyboardInterrupt.
    """
    flags = [] if multi_process else ["--in-process"]
    if out is not None:
        flags += ["--out", os.fspath(out)]
    if quiet:
        flags.append("--quiet")
    if not plots:
        flags.append("--no-plots")
    args, text = command_args(scenario, flags, overrides)
    return Run(load_core().run(args, text))
