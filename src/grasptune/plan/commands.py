"""CLI verb of the online path: ``plan`` (one camera view to ranked grasps).

:func:`register` adds it to the ``grasptune`` Typer app (``grasptune.cli`` calls it). Bad input
is a :class:`~grasptune.errors.GrasptuneError`: one line, exit status 2, nothing written. A
view in which no hand fits writes its JSON with an empty list, says so on stderr and exits
with status 3 (:data:`NO_GRASP_EXIT`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from grasptune import defaults
from grasptune.errors import GrasptuneError

INTRINSICS_HELP = (
    "Camera intrinsics: JSON (fx, fy, cx, cy, width, height, depth_scale) or a ROS CameraInfo YAML."
)
TABLE_HELP = (
    "auto (RANSAC), none, or the plane a,b,c,d (base frame with --camera-pose, else camera "
    "frame). Default: a capture's, else auto."
)


def parse_numbers(text: str, count: int, option: str) -> list[float]:
    """``count`` comma-separated finite numbers, or one clear error naming ``option``."""
    parts = [p for p in text.replace(" ", "").split(",") if p]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = []
    if len(values) != count or not all(abs(v) < float("inf") for v in values):
        raise GrasptuneError(f"{option} needs {count} comma-separated numbers, got {text!r}")
    return values


def register(app: typer.Typer) -> None:
    """Add ``plan`` to ``app``."""

    @app.command()
    def plan(
        out: Annotated[Path, typer.Option("--out", "-o", help="Grasps JSON file to write.")],
        depth: Annotated[
            Path | None, typer.Option(help="Depth image: 16-bit PNG (with --intrinsics) or .npy.")
        ] = None,
        intrinsics: Annotated[
            Path | None,
            typer.Option(
                help="Camera intrinsics: JSON (fx, fy, cx, cy, width, height, "
                "depth_scale) or a ROS CameraInfo YAML."
            ),
        ] = None,
        rectified: Annotated[
            bool,
            typer.Option(
                help="The depth image is a ROS image_rect one: use the CameraInfo's P, not K and D."
            ),
        ] = False,
        cloud: Annotated[
            Path | None,
            typer.Option(help="Point cloud in the camera frame instead: .ply, .pcd or .npy."),
        ] = None,
        capture: Annotated[
            Path | None,
            typer.Option(help="A capture folder (capture.json or NeRF transforms.json) instead."),
        ] = None,
        frame: Annotated[int, typer.Option(help="The capture's frame to plan on.")] = 0,
        camera_pose: Annotated[
            Path | None,
            typer.Option(help="Camera-to-base pose JSON (4x4, or position + quaternion xyzw)."),
        ] = None,
        model: Annotated[
            Path | None, typer.Option(help="Model file (default: the shipped base model).")
        ] = None,
        gripper: Annotated[
            str, typer.Option(help="Built-in gripper (franka, robotiq_2f85) or a YAML spec path.")
        ] = defaults.GRIPPER,
        top: Annotated[int, typer.Option(help="Grasps to keep, best first.")] = defaults.PLAN_TOP,
        table: Annotated[
            str | None,
            typer.Option(
                help="auto (RANSAC), none, or the plane a,b,c,d (base frame with "
                "--camera-pose, a capture's world frame with --capture, else camera frame). "
                "Default: a capture's, else auto."
            ),
        ] = None,
        crop: Annotated[
            str | None,
            typer.Option(
                help="Only grasp inside the box xmin,ymin,zmin,xmax,ymax,zmax (m), in --table's "
                "frame."
            ),
        ] = None,
        mask: Annotated[
            Path | None, typer.Option(help="Pixel mask (PNG or .npy, nonzero = object).")
        ] = None,
        color: Annotated[
            Path | None, typer.Option(help="Colour image to draw --show on (default: depth).")
        ] = None,
        num_samples: Annotated[
            int, typer.Option(help="Cloud points the hand search grows hands from.")
        ] = defaults.VIEW_SAMPLES,
        sensor: Annotated[
            str, typer.Option(help="Depth noise model for the table margin: d435, d415, ideal.")
        ] = defaults.SENSOR,
        seed: Annotated[int, typer.Option(help="Random seed.")] = defaults.SEED,
        npy: Annotated[
            Path | None, typer.Option(help="Also write the arrays as .npy files into this folder.")
        ] = None,
        show: Annotated[
            bool,
            typer.Option(help="Also write OUT.png (grasps on the image) and OUT.html (3D view)."),
        ] = False,
        overwrite: Annotated[bool, typer.Option(help="Replace existing output files.")] = False,
        as_json: Annotated[bool, typer.Option("--json", help="Print the JSON document.")] = False,
    ) -> None:
        """Ranked grasps for one depth view or point cloud, in the camera (and base) frame."""
        run_plan(**locals())


def run_plan(
    *,
    out: Path,
    depth: Path | None,
    intrinsics: Path | None,
    rectified: bool,
    cloud: Path | None,
    capture: Path | None,
    frame: int,
    camera_pose: Path | None,
    model: Path | None,
    gripper: str,
    top: int,
    table: str | None,
    crop: str | None,
    mask: Path | None,
    color: Path | None,
    num_samples: int,
    sensor: str,
    seed: int,
    npy: Path | None,
    show: bool,
    overwrite: bool,
    as_json: bool,
) -> None:
    """``grasptune plan``: read and check every input, plan, write the outputs."""
    import json

    import numpy as np

    from grasptune.io.paths import check_output_path
    from grasptune.plan import files

    sources = [name for name, value in (("--depth", depth), ("--cloud", cloud),
                                        ("--capture", capture)) if value is not None]  # fmt: skip
    if len(sources) != 1:
        raise GrasptuneError("give one of --depth (with --intrinsics), --cloud or --capture")
    if top < 1:
        raise GrasptuneError(f"--top must be at least 1, got {top}")
    if seed < 0:
        raise GrasptuneError(f"--seed must be 0 or more, got {seed}")
    if out.suffix.lower() != ".json":
        raise GrasptuneError(f"--out must be a .json file, got {out}")
    check_output_path(out, overwrite)
    pictures = (out.with_suffix(".png"), out.with_suffix(".html")) if show else ()
    for picture in pictures:
        check_output_path(picture, overwrite)
    if npy is not None:
        _check_npy_folder(npy, overwrite)

    camera_intrinsics = depth_image = colour_image = pixel_mask = None
    points = normals = None
    table_plane: object = defaults.PLAN_TABLE if table is None else table
    base_pose = None
    inputs: dict = {}
    if rectified and intrinsics is None:
        raise GrasptuneError("--rectified applies to --intrinsics (a ROS CameraInfo)")
    if depth is not None:
        if intrinsics is None:
            raise GrasptuneError("--depth needs --intrinsics (JSON or ROS CameraInfo YAML)")
        camera_intrinsics, depth_scale = files.read_intrinsics(intrinsics, rectified)
        depth_image = files.read_depth(depth, camera_intrinsics, depth_scale)
        inputs.update(depth=str(depth), intrinsics=str(intrinsics))
    elif cloud is not None:
        if intrinsics is not None or mask is not None:
            raise GrasptuneError("--intrinsics and --mask apply to --depth, not to --cloud")
        points, normals = files.read_cloud(cloud)
        inputs.update(cloud=str(cloud))
    else:
        if intrinsics is not None:
            raise GrasptuneError("a capture records its camera's intrinsics; drop --intrinsics")
        captured = files.read_capture_frame(capture, frame)
        camera_intrinsics, depth_image = captured.intrinsics, captured.depth
        colour_image = captured.color
        base_pose = captured.camera_to_world
        if table is None and captured.table is not None:
            table_plane = captured.table
        inputs.update(capture=str(capture), frame=frame, depth=str(captured.source))
    if camera_pose is not None:
        if capture is not None:
            raise GrasptuneError("a capture records its camera poses; drop --camera-pose")
        base_pose = files.read_pose(camera_pose)
        inputs["camera_pose"] = str(camera_pose)
    if mask is not None:
        pixel_mask = files.read_mask(mask, depth_image.shape)
    if color is not None:
        if depth_image is None:
            raise GrasptuneError("--color applies to a depth image, not to --cloud")
        colour_image = files.read_color(color, depth_image.shape)
    if isinstance(table_plane, str) and table_plane not in ("auto", "none"):
        table_plane = parse_numbers(table_plane, 4, "--table")
    crop_box = None if crop is None else np.reshape(parse_numbers(crop, 6, "--crop"), (2, 3))
    if crop_box is not None and not (crop_box[0] < crop_box[1]).all():
        raise GrasptuneError("--crop needs xmin < xmax, ymin < ymax and zmin < zmax")

    from grasptune.plan.output import write_planned_json, write_planned_npy
    from grasptune.plan.planner import GraspPlanner

    planner = GraspPlanner(
        None if model is None else model, gripper, num_samples=num_samples, sensor=sensor
    )
    planned = planner.plan(
        depth=depth_image,
        intrinsics=camera_intrinsics,
        cloud=points,
        normals=normals,
        camera_pose=base_pose,
        table=table_plane,
        crop_box=crop_box,
        mask=pixel_mask,
        top=top,
        seed=seed,
    )
    inputs.update(model=planner.scorer.name, seed=seed, num_samples=num_samples, sensor=sensor)
    # The JSON, which robots read, comes last: it is there only when every output was written.
    if npy is not None:
        write_planned_npy(planned, npy)
    if show:
        from grasptune.plan.show import draw_grasps_png, write_grasps_html

        if depth_image is not None and camera_intrinsics is not None:
            draw_grasps_png(
                pictures[0],
                colour_image if colour_image is not None else depth_image,
                camera_intrinsics,
                planned.poses,
                planned.widths,
                planned.scores,
                planner.gripper,
            )
        write_grasps_html(
            pictures[1],
            planned.cloud_camera(),
            planned.poses,
            planned.widths,
            planned.scores,
            planner.gripper,
        )
    write_planned_json(planned, out, inputs)
    if planned.notes:
        from grasptune.console import stderr_console

        for note in planned.notes:
            stderr_console().print(f"note: {note}", markup=False, highlight=False)
    if as_json:
        print(json.dumps(json.loads(out.read_text())))
    else:
        _print_summary(planned, out, pictures if show else (), npy)
    if len(planned) == 0:
        from grasptune.console import stderr_console

        stderr_console().print(
            f"grasptune: no grasp: {planned.num_candidates} hand candidates fit the "
            f"{0 if planned.cloud is None else len(planned.cloud)} object points of the view "
            "(wrote an empty list); "
            "is the object in view, within reach of the gripper, and the depth scale right?"
        )
        raise typer.Exit(NO_GRASP_EXIT)


#: Exit status of a plan that found no grasp (the JSON is written, with an empty list).
NO_GRASP_EXIT = 3


def _check_npy_folder(npy: Path, overwrite: bool) -> None:
    """Refuse an ``--npy`` folder that cannot be made or written, or that holds an earlier
    run's arrays without ``--overwrite``, before any work."""
    import os

    from grasptune.plan.output import earlier_npy

    if npy.exists() and not npy.is_dir():
        raise GrasptuneError(f"--npy must be a folder, and {npy} is a file")
    existing = npy
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise GrasptuneError(f"cannot make the --npy folder {npy}: {existing} is a file")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise GrasptuneError(f"cannot write the --npy folder {npy}: {existing} is not writable")
    stale = earlier_npy(npy)
    if stale and not overwrite:
        raise GrasptuneError(
            f"{npy} already holds grasp arrays ({stale[0].name}, ...); pass --overwrite to "
            "replace them"
        )


def _print_summary(planned, out: Path, pictures, npy: Path | None) -> None:
    from rich.console import Console
    from rich.table import Table

    frame = "base" if planned.camera_to_base is not None else "camera"
    positions = planned.poses_base if frame == "base" else planned.poses
    view = Table(
        title=f"{len(planned)} of {planned.num_candidates} candidates · {planned.gripper} · "
        f"{planned.seconds.get('total', 0.0):.2f} s"
    )
    for column in ("rank", "score", "width mm", f"position ({frame}) m", "approach"):
        view.add_column(column)
    for k in range(len(planned)):
        p = positions[k]
        view.add_row(
            str(k + 1),
            f"{planned.scores[k]:.3f}",
            f"{planned.widths[k] * 1000:.0f}",
            " ".join(f"{v:+.3f}" for v in p[:3, 3]),
            " ".join(f"{v:+.2f}" for v in p[:3, 0]),
        )
    console = Console()
    console.print(view)
    written = [str(out), *(str(p) for p in pictures if p.exists())]
    if npy is not None:
        written.append(f"{npy}/")
    console.print("wrote " + ", ".join(written))
