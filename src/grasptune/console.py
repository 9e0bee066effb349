"""The command line's stderr console and progress bar (used by ``cli`` and the stage commands).

Progress goes to stderr and is drawn only on a terminal, so piped output and logs stay clean.
"""

from __future__ import annotations

import sys
from contextlib import contextmanager


def stderr_console():
    """A rich console on stderr, without syntax highlighting."""
    from rich.console import Console

    return Console(stderr=True, highlight=False)


def progress_bar(console, *, rate: bool = False):
    """A transient bar: description, bar, done/total, [a ``rate`` field], elapsed time."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

    columns = ["[progress.description]{task.description}", BarColumn(), MofNCompleteColumn()]
    if rate:
        columns.append("[cyan]{task.fields[rate]}")
    columns.append(TimeElapsedColumn())
    return Progress(*columns, console=console, transient=True, disable=not console.is_terminal)


@contextmanager
def exit_on_interrupt(bar, message: str = "interrupted"):
    """Turn Ctrl-C inside the block into one stderr line and exit status 130.

    Args:
        bar: the running progress bar, stopped first so the line is not drawn over.
        message: what the user should know (e.g. that finished work is kept).
    """
    import typer

    try:
        yield
    except KeyboardInterrupt:
        bar.stop()
        print(f"grasptune: {message}", file=sys.stderr)
        raise typer.Exit(130) from None


def span_note(summary: dict) -> str | None:
    """One line on the trials whose object lay, between pads at its centre of mass, wider
    than the gripper opens for every horizontal closing axis
    (:mod:`grasptune.geometry.footprint`), or None where the summary does not split them or
    there were none."""
    wide, rest = summary.get("wider_than_opening"), summary.get("within_opening")
    if not wide or not rest or not wide["trials"]:
        return None

    def part(p: dict) -> str:
        text = f"{p['successes']} held"
        if summary.get("ceiling_k"):
            text += f", ceiling {p['ceiling_trials']}, ranking gap {p['ranking_gap']}"
        return text

    return (
        f"in {wide['trials']} of {summary['trials']} trials the object lay wider at its "
        f"centre of mass than the gripper opens (a gripper limit): {part(wide)}; "
        f"in the other {rest['trials']}: {part(rest)}"
    )


SUCCESS_COLUMNS = ("successes", "rate", "95 % CI", "ceiling", "ranking gap", "failures")
"""Columns of :func:`success_cells`."""


def success_cells(summary: dict) -> list[str]:
    """Table cells of one evaluation summary (:func:`grasptune.evaluation.trials.summarise`)."""
    causes = summary.get("blocked_by") or {}
    failures = ", ".join(
        f"{k} {v}"
        + (
            f" ({', '.join(f'{c} {n}' for c, n in causes.items())})"
            if k == "blocked" and causes
            else ""
        )
        for k, v in summary["reasons"].items()
        if k != "held"
    )
    if summary.get("ceiling_k"):
        ceiling = f"{summary['ceiling_trials']}/{summary['trials']} (K={summary['ceiling_k']})"
        gap = str(summary["ranking_gap"])
    else:
        ceiling = gap = "-"
    return [
        f"{summary['successes']}/{summary['trials']}",
        f"{summary['success_rate']:.0%}",
        f"{summary['ci95'][0]:.0%}–{summary['ci95'][1]:.0%}",
        ceiling,
        gap,
        failures or "-",
    ]
