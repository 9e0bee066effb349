"""CLI verbs of the reconstruction stage: ``capture-plan``, ``render-capture``, ``reconstruct``.

:func:`register` adds them to the ``grasptune`` Typer app (``grasptune.cli`` calls it). Each verb
parses its options, calls one library function and reports; errors are
:class:`~grasptune.errors.GrasptuneError` (one line, exit status 2, printed by ``cli.main``).
"""

from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path
from typing import Annotated

import typer

from grasptune import defaults
from grasptune.console import exit_on_interrupt, progress_bar, stderr_console
from grasptune.errors import GrasptuneError


@contextmanager
def _progress(console, description: str, total: int):
    with progress_bar(console) as bar:
        task = bar.add_task(description, total=total)

        def update(done: int, count: int) -> None:
            bar.update(task, completed=done, total=count)

        with exit_on_interrupt(bar):
            yield update


def _vector(text: str, option: str) -> tuple[float, float, float]:
    try:
        values = tuple(float(x) for x in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 3:
        raise GrasptuneError(f"{option} must be three numbers x,y,z in metres, got '{text}'")
    return values  # type: ignore[return-value]


def register(app: typer.Typer) -> None:
    """Add the reconstruction verbs to ``app``."""

    @app.command("capture-plan")
    def capture_plan(
        out: Annotated[Path, typer.Option("--out", "-o", help="Plan file to write (.json).")],
        views: Annotated[int, typer.Option(help="Number of views.")] = defaults.CAPTURE_VIEWS,
        object_distance: Annotated[
            float | None, typer.Option(help="Measured camera-to-object-centre depth, m.")
        ] = None,
        object_size: Annotated[
            float | None, typer.Option(help="Object diameter, m: distance from --fill.")
        ] = None,
        fill: Annotated[float, typer.Option(help="Share of the view the object fills.")] = (
            defaults.CAPTURE_FILL
        ),
        target: Annotated[str, typer.Option(help="Object centre x,y,z, m (world, z up).")] = (
            ",".join(f"{x:g}" for x in defaults.CAPTURE_TARGET)
        ),
        min_elevation: Annotated[float, typer.Option(help="Lowest view, degrees.")] = (
            defaults.CAPTURE_ELEVATION_DEG[0]
        ),
        max_elevation: Annotated[float, typer.Option(help="Highest view, degrees.")] = (
            defaults.CAPTURE_ELEVATION_DEG[1]
        ),
        width: Annotated[int, typer.Option(help="Image width, px (D435 colour FOV).")] = (
            defaults.IMAGE_WIDTH
        ),
        height: Annotated[int, typer.Option(help="Image height, px.")] = defaults.IMAGE_HEIGHT,
    ) -> None:
        """Plan camera poses over the upper hemisphere around the object."""
        from grasptune.reconstruct.plan import plan_views, save_plan
        from grasptune.sensing.camera import D435_COLOUR_640

        if not (16 <= width <= 4096 and 16 <= height <= 4096):
            raise GrasptuneError(
                f"--width and --height must be 16 to 4096 pixels, got {width} x {height}"
            )
        plan = plan_views(
            views,
            object_distance=object_distance,
            object_size=object_size,
            target=_vector(target, "--target"),
            intrinsics=D435_COLOUR_640.resized(width, height),
            fill=fill,
            elevation_deg=(min_elevation, max_elevation),
        )
        save_plan(plan, out)
        console = stderr_console()
        console.print(f"{len(plan)} views at {plan.distance:.3f} m ({plan.distance_rule}) -> {out}")

    @app.command("render-capture")
    def render_capture(
        object_path: Annotated[
            Path, typer.Argument(help="True mesh: OBJ, PLY, STL, OFF, GLB/glTF, URDF.")
        ],
        plan: Annotated[Path, typer.Option(help="Capture plan from capture-plan.")],
        out: Annotated[Path, typer.Option("--out", "-o", help="Capture folder to create.")],
        sensor: Annotated[str, typer.Option(help="Depth noise model: d435, d415, ideal.")] = (
            defaults.SENSOR
        ),
        noise_scale: Annotated[float, typer.Option(help="Factor on the depth noise σ.")] = (
            defaults.NOISE_SCALE
        ),
        seed: Annotated[int, typer.Option(help="Random seed of the sensor noise.")] = defaults.SEED,
        units: Annotated[str, typer.Option(help="Mesh units: auto, m, cm or mm.")] = (
            defaults.MESH_UNITS
        ),
    ) -> None:
        """Render a synthetic RGB-D capture of a mesh standing on a table."""
        from grasptune.reconstruct.plan import load_plan
        from grasptune.reconstruct.synthetic import render_capture_file
        from grasptune.sensing.sensor import get_sensor

        model = get_sensor(sensor, noise_scale)
        if seed < 0:
            raise GrasptuneError(f"--seed must be >= 0, got {seed}")
        total = len(load_plan(plan))
        console = stderr_console()
        with _progress(console, "rendering views", total) as update:
            path, notes = render_capture_file(object_path, plan, out, model, seed, units, update)
        for note in notes:
            console.print(f"note: {note}")
        console.print(f"{total} RGB-D frames ({model.name}, noise x{noise_scale:g}) -> {path}")

    @app.command("reconstruct")
    def reconstruct(
        capture: Annotated[Path, typer.Argument(help="Capture folder or its JSON file.")],
        out: Annotated[Path, typer.Option("--out", "-o", help="Mesh to write: OBJ/PLY/STL/OFF.")],
        voxel_size: Annotated[float, typer.Option(help="TSDF voxel, millimetres.")] = (
            defaults.VOXEL_SIZE * 1000.0
        ),
        trunc_voxels: Annotated[float, typer.Option(help="TSDF truncation, voxels.")] = (
            defaults.TRUNC_VOXELS
        ),
        max_edge: Annotated[float, typer.Option(help="Longest output edge, millimetres.")] = (
            defaults.MAX_EDGE * 1000.0
        ),
        smoothing: Annotated[int, typer.Option(help="Mesh smoothing passes.")] = (
            defaults.SMOOTHING_ITERATIONS
        ),
        smoothing_filter: Annotated[
            str, typer.Option(help="laplacian (default) or taubin (no shrinkage, more facets).")
        ] = defaults.SMOOTHING_FILTER,
        seed: Annotated[int, typer.Option(help="Seed of the table-plane RANSAC.")] = defaults.SEED,
        overwrite: Annotated[bool, typer.Option(help="Replace an existing mesh.")] = False,
    ) -> None:
        """Fuse posed depth images into a watertight mesh ready for generate."""
        from grasptune.reconstruct.capture import read_capture
        from grasptune.reconstruct.fusion import FusionConfig
        from grasptune.reconstruct.output import reconstruct_file

        config = FusionConfig(
            voxel_size=voxel_size / 1000.0,
            trunc_voxels=trunc_voxels,
            max_edge=max_edge / 1000.0,
            smoothing_iterations=smoothing,
            smoothing_filter=smoothing_filter,
            seed=seed,
        )
        frames = len(read_capture(capture))
        console = stderr_console()
        with _progress(console, "fusing frames", frames) as update:
            result = reconstruct_file(capture, out, config, update, overwrite=overwrite)
        for note in result.notes:
            console.print(f"note: {note}")
        extents = " x ".join(f"{e * 1000:.1f}" for e in result.extents)
        console.print(
            f"{result.frames} frames -> {result.out}: {result.faces:,} faces, "
            f"{'watertight' if result.watertight else 'NOT watertight'}, {extents} mm, "
            f"{result.volume * 1e6:.1f} cm3 (sidecar {result.sidecar.name})"
        )
        console.print("time: " + "  ".join(f"{k} {v:.2f}s" for k, v in result.timings.items()))
