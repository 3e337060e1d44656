"""The errors `formation` raises, from Python and from its Rust core (`formation._core`).

The Rust core imports this module and calls each class with the positional arguments of its
`__init__`, in order. Every class keeps its arguments as attributes of the same names, and
`str(error)` is the message alone. The classes pickle (for `multiprocessing` and
`concurrent.futures`), since `__reduce__` hands back every argument, not only the message.

    FormationError            anything formation raises on purpose
    |- ScenarioError          a scenario that does not parse or validate (exit 2)
    |- UsageError             a bad option or option value (also a ValueError; exit 2)
    |- RunError               a run that started and failed (exit 1)
    `- Diverged               a run whose state left the finite range (exit 3)
"""

from __future__ import annotations

__all__ = ["FormationError", "ScenarioError", "UsageError", "RunError", "Diverged"]


class FormationError(Exception):
    """The base of every error formation raises on purpose; `str(e)` is `e.message`."""

    def __init__(self, message: str, *rest: object) -> None:
        super().__init__(message, *rest)
        self.message = message

    def __str__(self) -> str:
        return self.message

    def __reduce__(self):
        return (type(self), self.args)


class ScenarioError(FormationError):
    """A scenario that does not parse or validate.

    Attributes: `message`; `file`, the scenario's label (a path, a shipped name or `"<string>"`)
    or None; `line` and `column`, 1-based, of the offending TOML, or None when the error is not
    tied to one place; `field`, the dotted field (`followers[2].l_d`) or None.
    """

    def __init__(self, message: str, file: str | None = None, line: int | None = None,
                 column: int | None = None, field: str | None = None) -> None:
        super().__init__(message, file, line, column, field)
        self.file = file
        self.line = line
        self.column = column
        self.field = field


class UsageError(FormationError, ValueError):
    """A bad command-line option or option value (clap's message); also a `ValueError`."""

    def __init__(self, message: str) -> None:
        super().__init__(message)


class RunError(FormationError):
    """A run that started and failed (a process died, a step hung, a write failed).

    Attributes: `message`; `folder`, the run folder (str) when one was made, else None.
    """

    def __init__(self, message: str, folder: str | None = None) -> None:
        super().__init__(message, folder)
        self.folder = folder


class Diverged(FormationError):
    """A run whose state left the finite range; its log and summary are written.

    Attributes: `message`; `robot`, the robot id; `step`, the step it was detected at;
    `quantity`, the state field that diverged (e.g. `"v"`); `folder`, the run folder (str).
    """

    def __init__(self, message: str, robot: int = -1, step: int = -1, quantity: str = "",
                 folder: str = "") -> None:
        super().__init__(message, robot, step, quantity, folder)
        self.robot = robot
        self.step = step
        self.quantity = quantity
        self.folder = folder
