"""CLI verb ``batch``: datasets for many objects, locally or on a Ray cluster.

:func:`register` adds it to the ``grasptune`` Typer app. Bad input is one line and exit
status 2 before any work; a failed object is recorded in the manifest and the rest go on (the
command then exits with status 1).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from grasptune import defaults


def register(app: typer.Typer) -> None:
    """Add ``batch`` to ``app``."""

    @app.command()
    def batch(
        objects: Annotated[
            list[str],
            typer.Argument(help="Mesh files, folders of meshes, glob patterns or list files."),
        ],
        out: Annotated[Path, typer.Option("--out", "-o", help="Batch folder (created).")],
        masses: Annotated[
            Path | None, typer.Option(help="CSV of name,mass_kg rows (name = file stem).")
        ] = None,
        ray: Annotated[
            str | None,
            typer.Option(help="Run each object as a Ray task: local, auto or HOST:PORT."),
        ] = None,
        workers: Annotated[
            int, typer.Option(help="Simulation threads here (CPUs of a local Ray).")
        ] = defaults.SIM_WORKERS,
        gripper: Annotated[
            str, typer.Option(help="Built-in gripper (franka, robotiq_2f85) or a YAML spec path.")
        ] = defaults.GRIPPER,
        method: Annotated[str, typer.Option(help="orientation or antipodal.")] = defaults.METHOD,
        num_grasps: Annotated[
            int, typer.Option(help="Distinct grasps per object.")
        ] = defaults.NUM_GRASPS,
        seed: Annotated[int, typer.Option(help="Random seed of every object.")] = defaults.SEED,
        spacing: Annotated[float, typer.Option(help="Surface sample spacing, millimetres.")] = (
            defaults.SPACING * 1000.0
        ),
        units: Annotated[
            str, typer.Option(help="Mesh units of every object: auto, m, cm or mm.")
        ] = defaults.MESH_UNITS,
        simulate: Annotated[
            bool, typer.Option(help="Rescore every grasp in MuJoCo (--no-simulate: skip).")
        ] = True,
        baseline: Annotated[
            bool, typer.Option(help="Also generate with the antipodal baseline.")
        ] = False,
    ) -> None:
        """Generate (and simulate) datasets for many objects; resumable, one task per object."""
        import sys

        from grasptune.batch.objects import batch_objects, read_masses, unmatched_masses
        from grasptune.batch.runner import BatchConfig, run_batch
        from grasptune.console import exit_on_interrupt, progress_bar, stderr_console
        from grasptune.kernels import sleep_between_kernels
        from grasptune.pipeline import GenerateConfig
        from grasptune.sim.runner import SimulateConfig

        sleep_between_kernels()  # before a local Ray starts its workers: they inherit it
        given = read_masses(masses) if masses else {}
        found = batch_objects(objects, given)
        config = BatchConfig(
            generate=GenerateConfig(
                gripper=gripper,
                method=method,
                num_grasps=num_grasps,
                seed=seed,
                spacing=spacing / 1000.0,
                units=units,
            ),
            simulate=SimulateConfig(workers=workers) if simulate else None,
            baseline=baseline,
            ray=ray,
            workers=workers,
        )
        console = stderr_console()
        unknown = unmatched_masses(found, given)
        if unknown:
            shown = ", ".join(unknown[:5]) + (
                f" and {len(unknown) - 5} more" if len(unknown) > 5 else ""
            )
            console.print(f"note: {masses} names objects not in the batch: {shown}")
        with progress_bar(console) as bar:
            task = bar.add_task("objects", total=len(found))

            def progress(done: int, total: int, name: str, entry: dict | None) -> None:
                state = "up to date" if entry is None else entry["status"]
                bar.update(task, completed=done, description=f"{name}: {state}")
                if entry is not None and entry["status"] == "failed":
                    bar.console.print(f"[red]failed[/red] {name}: {entry['error']}")

            with exit_on_interrupt(
                bar, "interrupted; the objects finished so far are kept and a re-run does the rest"
            ):
                result = run_batch(found, out, config, progress)
        _print_table(result)
        if result.failed:
            sys.exit(1)


#: Objects whose loader notes the command prints (the manifest keeps every object's).
NOTES_SHOWN = 10


def _print_table(result) -> None:
    from rich.console import Console
    from rich.table import Table

    from grasptune.batch.runner import MANIFEST, summary

    data = summary(result)
    view = Table(
        title=f"{data['done']} of {data['objects']} objects done ({data['ran']} run, "
        f"{data['skipped']} up to date) in {data['seconds']:.1f} s -> {result.out}"
    )
    for column in ("object", "status", "grasps", "held", "s"):
        view.add_column(column)
    for row in data["rows"]:
        held = "" if row["held_rate"] is None else f"{row['held_rate']:.0%}"
        seconds = "" if row["seconds"] is None else f"{row['seconds']:.1f}"
        status = row["status"] if row["status"] == "done" else f"failed: {row['error']}"
        view.add_row(row["object"], status, str(row["grasps"] or ""), held, seconds)
    shown = Console()
    shown.print(view)
    # What the loader changed (a rescale, a repair), as generate says; the manifest has all.
    noted = [(n, result.entries[n].get("notes")) for n in result.ran if n in result.entries]
    noted = [(name, notes) for name, notes in noted if notes]
    for name, notes in noted[:NOTES_SHOWN]:
        shown.print(f"note: {name}: {'; '.join(notes)}", markup=False, highlight=False)
    if len(noted) > NOTES_SHOWN:
        more = len(noted) - NOTES_SHOWN
        shown.print(f"notes of {more} more objects: {result.out / MANIFEST}", markup=False)
