"""The command line's stderr console and progress bar (used by ``cli`` and the stage commands).

Progress goes to stderr and is drawn only on a terminal, so piped output and logs stay clean.
"""

from __future__ import annotations

import signal
import sys
import threading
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
def interrupts_held():
    """Hold Ctrl-C (SIGINT) and SIGTERM during the block and raise them as
    ``KeyboardInterrupt`` after it.

    For code that catches ``BaseException`` and would lose an interrupt: trimesh's optional
    imports do, so a Ctrl-C in the first second of a command used to be ignored. Outside the
    main thread (where Python delivers signals) the block runs as it is.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received: list[int] = []
    previous = {
        number: signal.signal(number, lambda number, frame: received.append(number))
        for number in (signal.SIGINT, signal.SIGTERM)
    }
    try:
        yield
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)
    if received:
        raise KeyboardInterrupt


@contextmanager
def exit_on_interrupt(bar, message: str = "interrupted"):
    """Turn Ctrl-C inside the block into one stderr line and exit status 130.

    Args:
        bar: the running progress bar, stopped first so the line is not drawn over.
        message: what the user should know (e.g. that finished work is kept).
    """
    import typer

    from grasptune.interrupts import report

    try:
        yield
    except KeyboardInterrupt:
        bar.stop()
        print(f"grasptune: {message}", file=sys.stderr)
        report(message)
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


SUCCESS_COLUMNS = ("success", "95 % CI", "ceiling", "ranking gap", "failures")
"""Columns of :func:`success_cells`."""

#: Readable names of the block causes of :func:`grasptune.sim.tabletop.check_picks` and of
#: :data:`grasptune.learn.truth.DECOMPOSITION_BLOCK`.
BLOCK_CAUSE_NAMES = {
    "table_grasp": "table at the grasp",
    "table_pregrasp": "table at the pre-grasp",
    "object_grasp": "object at the grasp",
    "object_pregrasp": "object at the pre-grasp",
    "decomposition": "decomposition artefact (the true mesh is free)",
}


def most_frequent_first(counts: dict[str, int]) -> list[tuple[str, int]]:
    """``counts``' items, the largest first (ties by name)."""
    return sorted(counts.items(), key=lambda item: (-item[1], item[0]))


def failure_counts(reasons: dict[str, int]) -> list[tuple[str, int]]:
    """The failure reasons of a summary's ``reasons`` (every reason but ``held``, none with a
    count of 0) and their counts, the most frequent first."""
    counts = {reason: int(n) for reason, n in reasons.items() if reason != "held" and n}
    return most_frequent_first(counts)


def success_cells(summary: dict) -> list[str]:
    """Table cells of one evaluation summary (:func:`grasptune.evaluation.trials.summarise`),
    in the order of :data:`SUCCESS_COLUMNS`.

    The failures cell lists each failure reason with its count, the most frequent first; what
    blocked the blocked picks is :func:`blocked_note`'s line, and the ceiling's K is
    :func:`success_table`'s caption, so that the table fits an 80-column terminal.
    """
    failures = ", ".join(
        f"{reason.replace('_', ' ')} {count}"
        for reason, count in failure_counts(summary["reasons"])
    )
    if summary.get("ceiling_k"):
        ceiling = f"{summary['ceiling_trials']}/{summary['trials']}"
        gap = str(summary["ranking_gap"])
    else:
        ceiling = gap = "-"
    return [
        f"{summary['success_rate']:.0%} ({summary['successes']}/{summary['trials']})",
        f"{summary['ci95'][0]:.0%}–{summary['ci95'][1]:.0%}",
        ceiling,
        gap,
        failures or "-",
    ]


#: The failures column's narrowest width, characters: "dropped 20," on one line.
FAILURES_MIN_WIDTH = 11


def success_table(
    title: str, label: str, rows: list[tuple[str, dict]], caption: str = "", width: int = 80
):
    """A rich table of evaluation summaries, one row per ``(name, summary)`` of ``rows``.

    The figures' columns get the width of their cells; the names and the failures share what
    is left of ``width``: whole names where the failures then fit on one line, else names
    broken between words, each word (an object's whole name) kept whole where that leaves the
    failures :data:`FAILURES_MIN_WIDTH` characters. A longer word folds onto the next line and
    the failures break between reasons: nothing is cut.

    Args:
        title: above the table.
        label: the header of the names' column (``model``, ``object``).
        rows: each row's name and :func:`grasptune.evaluation.trials.summarise` summary.
        caption: below the table, after the ceiling's K where the summaries have one.
        width: the console's width, characters.
    """
    from rich.table import Table

    ks = {s.get("ceiling_k") for _, s in rows} - {None, 0}
    notes = [f"ceiling: trials where the pick or one of K = {k} more candidates held" for k in ks]
    view = Table(title=title, caption="; ".join([*notes, caption] if caption else notes) or None)
    cells = [success_cells(summary) for _, summary in rows]
    # a header wraps between its words ("ranking gap" heads one- or two-digit cells)
    headers = [max(len(word) for word in c.split()) for c in SUCCESS_COLUMNS[:-1]]
    figures = [max([h, *(len(row[j]) for row in cells)]) for j, h in enumerate(headers)]
    borders_and_padding = 3 * (len(SUCCESS_COLUMNS) + 1) + 1
    left = width - borders_and_padding - sum(figures)
    word = max((len(w) for name, _ in rows for w in name.split()), default=1)
    full = max((len(name) for name, _ in rows), default=1)
    one_line = max((len(row[-1]) for row in cells), default=1)  # the failures unbroken
    if left >= FAILURES_MIN_WIDTH + len(label):
        # whole names where the failures still fit on one line, else whole words (to 18+)
        names = min(full, max(left - one_line, min(word, left - FAILURES_MIN_WIDTH)))
        names = max(names, len(label))
        view.add_column(label, min_width=names, max_width=names, overflow="fold")
        for column, cell_width in zip(SUCCESS_COLUMNS[:-1], figures, strict=True):
            view.add_column(column, min_width=cell_width, max_width=cell_width)
        view.add_column(SUCCESS_COLUMNS[-1], max_width=left - names, overflow="fold")
        for row in cells:  # break the failures between reasons, never inside "dropped 22"
            row[-1] = _pack(row[-1].split(", "), left - names)
    else:  # a narrower console than the figures need: rich wraps every column as it can
        for column in (label, *SUCCESS_COLUMNS):
            view.add_column(column, overflow="fold")
    for (name, _), row in zip(rows, cells, strict=True):
        view.add_row(name, *row)
    return view


def _pack(phrases: list[str], width: int) -> str:
    """``phrases`` joined by ", ", a new line started where the next one would pass ``width``
    characters (a phrase longer than that is left to fold)."""
    lines: list[str] = []
    for i, phrase in enumerate(phrases):
        piece = phrase + ("," if i < len(phrases) - 1 else "")
        if lines and len(lines[-1]) + 1 + len(piece) <= width:
            lines[-1] += " " + piece
        else:
            lines.append(piece)
    return "\n".join(lines)


def blocked_note(summary: dict) -> str | None:
    """One line on what the blocked picks' open hands hit, the most frequent first, or None
    where no pick was blocked or the summary does not say why."""
    causes = summary.get("blocked_by") or {}
    if not causes:
        return None
    listed = ", ".join(f"{BLOCK_CAUSE_NAMES.get(c, c)} {n}" for c, n in most_frequent_first(causes))
    return f"blocked {sum(causes.values())}: {listed}"


def summary_notes(summary: dict) -> list[str]:
    """The lines printed under an evaluation summary's row: :func:`blocked_note` and
    :func:`span_note`, those that apply."""
    return [note for note in (blocked_note(summary), span_note(summary)) if note]
