"""The one progress bar of the CLI: transient, on stderr, only on a terminal, shown once the step knows its total.

Shown only after validation (the step calls ``start`` with its total), so that an error stays the one
line on stderr; on a piped stderr there is no bar at all.
"""

from __future__ import annotations

from rich.console import Console
from rich.progress import (
    BarColumn,
    Progress,
    ProgressColumn,
    TaskID,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)


class StepBar:
    """Progress of one pipeline step.

    Parameters
    ----------
    label : str
        The first description of the bar (``advance`` may change it).
    eta : bool
        Also show the estimated time remaining.
    """

    def __init__(self, label: str, *, eta: bool = False) -> None:
        columns: list[ProgressColumn] = [
            TextColumn("{task.description:<34}"),
            BarColumn(),
            TextColumn("{task.percentage:>3.0f}%"),
            TimeElapsedColumn(),
        ]
        if eta:
            columns += [TextColumn("ETA"), TimeRemainingColumn()]
        err = Console(stderr=True)
        self.label = label
        self.bar = Progress(*columns, console=err, transient=True, disable=not err.is_terminal)
        self.task: TaskID | None = None

    def start(self, total: float) -> None:
        """Show the bar for ``total`` units of work."""
        self.bar.start()
        self.task = self.bar.add_task(self.label, total=total)

    def advance(self, n: float, label: str) -> None:
        """``n`` more units done, now on ``label``."""
        if self.task is not None:
            self.bar.update(self.task, advance=n, description=label)

    def update(self, done: float, _total: float) -> None:
        """``done`` units done in all."""
        if self.task is not None:
            self.bar.update(self.task, completed=done)

    def __enter__(self) -> StepBar:
        return self

    def __exit__(self, *exc: object) -> None:
        if self.task is not None:
            self.bar.stop()
