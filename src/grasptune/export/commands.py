"""CLI verb ``export``: a dataset → GraspNet ``.npy``, ACRONYM ``.h5`` or PointNetGPD ``.npz``.

:func:`register` adds it to the ``grasptune`` Typer app. Errors are
:class:`~grasptune.errors.GrasptuneError` (one line, exit status 2, printed by ``cli.main``); the
file is written atomically, so a failed or interrupted export leaves no output.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from grasptune import defaults
from grasptune.console import exit_on_interrupt, progress_bar, stderr_console


def register(app: typer.Typer) -> None:
    """Add the ``export`` verb to ``app``."""

    @app.command()
    def export(
        dataset: Annotated[Path, typer.Argument(help="A grasptune dataset (.h5).")],
        fmt: Annotated[
            str,
            typer.Option(
                "--format", "-f", help="graspnet (.npy), acronym (.h5) or pointnetgpd (.npz)."
            ),
        ],
        out: Annotated[Path, typer.Option("--out", "-o", help="File to write.")],
        scores: Annotated[
            str,
            typer.Option(
                help="auto (simulation when the dataset has one, else force closure), "
                "force-closure or sim."
            ),
        ] = defaults.EXPORT_SCORES,
        sim: Annotated[
            str | None, typer.Option(help="Simulation result to use (default: the newest).")
        ] = None,
        object_id: Annotated[
            int | None,
            typer.Option(
                help=f"GraspNet: the object id column (default {defaults.GRASPNET_OBJECT_ID})."
            ),
        ] = None,
        base_offset: Annotated[
            float | None,
            typer.Option(
                help="ACRONYM: hand base to grasp point, mm (default from the gripper: "
                "103.4 for franka)."
            ),
        ] = None,
        overwrite: Annotated[bool, typer.Option(help="Replace an existing output file.")] = False,
    ) -> None:
        """Convert a dataset's grasps to GraspNet, ACRONYM or PointNetGPD files."""
        from grasptune.export.exporter import export_dataset

        console = stderr_console()
        with progress_bar(console) as bar:
            bar.add_task(f"export {fmt}", total=None)
            with exit_on_interrupt(bar, "interrupted; nothing was written"):
                result = export_dataset(
                    dataset,
                    out,
                    fmt,
                    scores=scores,
                    sim=sim,
                    object_id=object_id,
                    base_offset=None if base_offset is None else base_offset / 1000.0,
                    overwrite=overwrite,
                )
        for note in result.notes:
            console.print(f"note: {note}")
        console.print(
            f"wrote {result.out}: {result.num_grasps} grasps, {result.format}, "
            f"scores from {result.score_source}"
        )
