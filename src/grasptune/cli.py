"""The ``grasptune`` command line: the only module that parses arguments or prints.

Every verb parses, calls one pipeline function and reports. A :class:`GrasptuneError` ends the
command with one line on stderr and exit status 2; an interrupt with status 130. Neither leaves a
partial output file (the dataset is written atomically).
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Annotated

import typer

from grasptune import defaults
from grasptune.console import exit_on_interrupt, progress_bar, stderr_console
from grasptune.errors import GrasptuneError

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="Fast grasp annotation and fine-tuning for novel objects.",
    pretty_exceptions_enable=False,
)


@app.command()
def generate(
    object_path: Annotated[
        Path, typer.Argument(help="Mesh file: OBJ, PLY, STL, OFF, GLB/glTF, URDF.")
    ],
    out: Annotated[Path, typer.Option("--out", "-o", help="Dataset file to write (.h5).")],
    gripper: Annotated[
        str, typer.Option(help="Built-in gripper (franka, robotiq_2f85) or a YAML spec path.")
    ] = defaults.GRIPPER,
    method: Annotated[str, typer.Option(help="orientation (the method) or antipodal.")] = (
        defaults.METHOD
    ),
    num_grasps: Annotated[int, typer.Option(help="Distinct grasps to keep.")] = defaults.NUM_GRASPS,
    seed: Annotated[int, typer.Option(help="Random seed; same seed, same grasps.")] = defaults.SEED,
    spacing: Annotated[float, typer.Option(help="Surface sample spacing, millimetres.")] = (
        defaults.SPACING * 1000.0
    ),
    region_points: Annotated[int, typer.Option(help="Points per closing region.")] = (
        defaults.REGION_POINTS
    ),
    units: Annotated[str, typer.Option(help="Mesh units: auto, m, cm or mm.")] = (
        defaults.MESH_UNITS
    ),
    directions: Annotated[int, typer.Option(help="Approach directions (orientation).")] = (
        defaults.NUM_DIRECTIONS
    ),
    rolls: Annotated[int, typer.Option(help="Rolls about each approach, even.")] = (
        defaults.NUM_ROLLS
    ),
    dedup_distance: Annotated[float, typer.Option(help="Duplicate tolerance, mm.")] = (
        defaults.DEDUP_DISTANCE * 1000.0
    ),
    dedup_angle: Annotated[float, typer.Option(help="Duplicate tolerance, degrees.")] = (
        defaults.DEDUP_ANGLE_DEG
    ),
    max_friction: Annotated[
        float | None,
        typer.Option(
            help=f"Keep grasps force-closed at this mu or less (default {defaults.MAX_FRICTION}, "
            "or the value a reconstruction's sidecar recommends)."
        ),
    ] = None,
    contacts: Annotated[
        str,
        typer.Option(
            help="Contacts where the pads first touch over their whole face (pads), or where "
            "the closing axis meets the surface (centre-line, as Dex-Net)."
        ),
    ] = defaults.CONTACT_MODEL,
    normal_radius: Annotated[
        float,
        typer.Option(
            help="Contact normals: mean surface normal within this radius, mm (0: the "
            "contact triangle's own)."
        ),
    ] = defaults.NORMAL_RADIUS * 1000.0,
    observed_only: Annotated[
        bool,
        typer.Option(
            "--observed-only/--any-surface",
            help="On a reconstruction, keep only grasps whose contacts rest on surface a camera "
            "saw (its .observed.npz); no effect on other meshes.",
        ),
    ] = defaults.OBSERVED_ONLY,
    mass: Annotated[
        float | None,
        typer.Option(help="Object mass, kg, stored with the dataset for simulate/finetune."),
    ] = None,
    overwrite: Annotated[bool, typer.Option(help="Replace an existing output file.")] = False,
) -> None:
    """Generate force-closed, collision-free, distinct grasps for one object."""
    from grasptune.kernels import sleep_between_kernels
    from grasptune.pipeline import GenerateConfig, default_max_friction
    from grasptune.pipeline import generate as run_generate

    sleep_between_kernels()
    console = stderr_console()
    if max_friction is None:
        max_friction, advised = default_max_friction(object_path)
        if advised:
            console.print(
                f"note: max friction {max_friction:g} from the reconstruction's sidecar "
                "(pass --max-friction to override)"
            )

    config = GenerateConfig(
        gripper=gripper,
        method=method,
        num_grasps=num_grasps,
        seed=seed,
        spacing=spacing / 1000.0,
        region_points=region_points,
        units=units,
        num_directions=directions,
        num_rolls=rolls,
        dedup_distance=dedup_distance / 1000.0,
        dedup_angle_deg=dedup_angle,
        max_friction=max_friction,
        contact_model=contacts,
        normal_radius=normal_radius / 1000.0,
        observed_only=observed_only,
        mass=mass,
    )
    with progress_bar(console) as bar:
        task = bar.add_task(f"{method} grasps", total=num_grasps)

        def progress(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        with exit_on_interrupt(bar, "interrupted; nothing was written"):
            result = run_generate(object_path, out, config, progress, overwrite=overwrite)
    _print_generate_summary(result, console)


def _print_generate_summary(result, console) -> None:
    import numpy as np
    from rich.table import Table

    from grasptune.constants import POINTNETGPD_FRICTION_SWEEP
    from grasptune.geometry.force_closure import sweep_labels

    for note in result.notes:
        console.print(f"note: {note}")
    funnel = result.funnel
    table = Table(title=f"{result.object_name}: {funnel['kept']} grasps -> {result.out}")
    table.add_column("stage")
    table.add_column("candidates", justify="right")
    table.add_row("tried", f"{funnel['tried']:,}")
    for stage, count in funnel["removed"].items():
        table.add_row(f"removed: {stage.replace('_', ' ')}", f"{count:,}")
    table.add_row("distinct", f"{funnel['distinct']:,}")
    table.add_row("kept", f"{funnel['kept']:,}")
    console.print(table)
    mu = result.min_friction
    q = np.quantile(mu, [0.1, 0.25, 0.5, 0.75, 0.9])
    console.print(
        "min friction (force closure): "
        + "  ".join(f"q{p}={v:.2f}" for p, v in zip((10, 25, 50, 75, 90), q))
    )
    labels = sweep_labels(mu, POINTNETGPD_FRICTION_SWEEP)
    levels, counts = np.unique(labels, return_counts=True)
    console.print(
        "PointNetGPD labels: " + "  ".join(f"mu<={lv:g}: {c}" for lv, c in zip(levels, counts))
    )
    console.print("time: " + "  ".join(f"{k} {v:.2f}s" for k, v in result.timings.items()))
    if result.exhausted:
        console.print(
            f"only {funnel['kept']} distinct grasps found after {funnel['tried']:,} candidates "
            "(the whole sweep, the candidate budget, or 2,000,000 candidates in a row that "
            "added almost none)"
        )


@app.command()
def warmup() -> None:
    """Compile and cache the numba kernels now (once per install; make does it)."""
    from grasptune.kernels import warm_up

    seconds = warm_up()
    stderr_console().print(f"kernels compiled and cached in {seconds:.1f} s")


@app.command()
def info(
    dataset: Annotated[Path, typer.Argument(help="A grasptune dataset (.h5).")],
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """Summarise a dataset."""
    from grasptune.io.dataset import summary

    data = summary(dataset)
    if as_json:
        print(json.dumps(data, indent=2))
        return
    from rich.console import Console

    console = Console(highlight=False)
    details = data["object_details"]
    console.print(f"[bold]{data['object']}[/bold]  ({details['source']})")
    extents = " x ".join(f"{e * 1000:.1f}" for e in details["extents_m"])
    volume = details["volume_m3"]
    volume = "not recorded" if volume is None else f"{volume * 1e6:.1f} cm3"
    mass = details.get("mass_kg")
    mass = "not recorded (simulated at a density)" if mass is None else f"{mass * 1000:g} g"
    console.print(f"  extents {extents} mm, volume {volume}, mass {mass}")
    console.print(f"  gripper {data['gripper']}, method {data['method']}, seed {data['seed']}")
    console.print(f"  {data['num_grasps']} grasps, {data['region_points']} points per region")
    quant = data["min_friction_quantiles"]
    console.print(
        "  min friction: " + "  ".join(f"{k}={v:.2f}" for k, v in quant.items() if v is not None)
    )
    console.print(
        "  PointNetGPD labels: "
        + ", ".join(f"mu={k}: {v}" for k, v in data["pointnetgpd_labels"].items())
    )
    console.print(f"  mean asymmetry weight {data['asymmetry_weight_mean']:.3f}")
    for stage, steps in data["timings"].items():
        console.print(f"  {stage}: " + "  ".join(f"{k} {v:.2f}s" for k, v in steps.items()))
    for name, sim in data.get("sims", {}).items():
        at = "" if sim.get("mass") is None else f" at {sim['mass'] * 1000:.4g} g"
        console.print(
            f"  simulated ({name}){at}: {sim['held']} of {sim['trials']} held "
            f"({sim['held_rate']:.1%}), mean score {sim['score_mean']:.3f}, "
            f"{sim['wall_s']:.1f}s"
        )


@app.command()
def simulate(
    dataset: Annotated[Path, typer.Argument(help="A dataset written by generate (.h5).")],
    force_limit: Annotated[
        float | None,
        typer.Option(help="Finger force cap, N (default: the gripper's, 25 N for built-ins)."),
    ] = None,
    workers: Annotated[int, typer.Option(help="Threads (or Ray CPUs with --ray local).")] = (
        defaults.SIM_WORKERS
    ),
    ray: Annotated[
        str | None,
        typer.Option(help="Ray cluster address ('auto' for a running one, 'local' to start one)."),
    ] = None,
    mass: Annotated[
        float | None, typer.Option(help="Object mass, kg (default: the dataset's, if recorded).")
    ] = None,
    density: Annotated[
        float | None,
        typer.Option(help=f"Object density, kg/m^3 (default {defaults.DENSITY:g} without --mass)."),
    ] = None,
    friction: Annotated[float, typer.Option(help="Pad-object Coulomb friction.")] = (
        defaults.FRICTION
    ),
    max_close_shift: Annotated[
        float, typer.Option(help="Fail when closing moves the object more, mm.")
    ] = defaults.MAX_CLOSE_SHIFT * 1000.0,
    max_close_rotation: Annotated[
        float, typer.Option(help="Fail when closing turns the object more, degrees.")
    ] = math.degrees(defaults.MAX_CLOSE_ROTATION),
    max_slip: Annotated[float, typer.Option(help="Dropped past this slip in the hand, mm.")] = (
        defaults.MAX_SLIP * 1000.0
    ),
    max_slip_rotation: Annotated[
        float, typer.Option(help="Dropped past this rotation in the hand, degrees.")
    ] = math.degrees(defaults.MAX_SLIP_ROTATION),
    limit: Annotated[
        int | None, typer.Option(help="Simulate only the first N grasps (a quick look).")
    ] = None,
    overwrite: Annotated[bool, typer.Option(help="Replace results of the same protocol.")] = False,
) -> None:
    """Rescore grasps in MuJoCo: force-limited close, lift and turn; adds /scores/sim/<protocol>."""
    from grasptune.sim.protocol import SimProtocol
    from grasptune.sim.runner import SimulateConfig
    from grasptune.sim.runner import simulate as run_simulate

    for option, value, unit in (
        ("--max-close-shift", max_close_shift, "mm"),
        ("--max-close-rotation", max_close_rotation, "degrees"),
        ("--max-slip", max_slip, "mm"),
        ("--max-slip-rotation", max_slip_rotation, "degrees"),
    ):  # checked here, in the units typed; the protocol checks its own in SI units
        if not (math.isfinite(value) and value > 0):
            raise GrasptuneError(f"{option} must be a positive number of {unit}, got {value:g}")
    protocol = SimProtocol(
        force_limit=force_limit,
        friction=friction,
        max_close_shift=max_close_shift / 1000.0,
        max_close_rotation=math.radians(max_close_rotation),
        max_slip=max_slip / 1000.0,
        max_slip_rotation=math.radians(max_slip_rotation),
    )
    config = SimulateConfig(
        protocol=protocol, mass=mass, density=density, workers=workers, ray=ray, limit=limit
    )
    console = stderr_console()
    with progress_bar(console, rate=True) as bar:
        task = bar.add_task("trials", total=None, rate="")
        clock: dict[str, float] = {}

        def progress(done: int, total: int) -> None:
            import time

            now = time.perf_counter()
            first = clock.setdefault("start", now)
            base = clock.setdefault("base", done)
            rate = (done - base) / (now - first) if now > first else 0.0
            bar.update(task, completed=done, total=total, rate=f"{rate:.0f} trials/s")

        with exit_on_interrupt(
            bar,
            "interrupted; the chunks of trials finished so far are kept (none before the first "
            "ends) and a re-run continues from them",
        ):
            result = run_simulate(
                dataset, config, progress, overwrite=overwrite, status=console.print
            )
    _print_simulate_summary(result, console)


def _print_simulate_summary(result, console) -> None:
    from rich.table import Table

    outcomes = result.outcomes
    n = len(outcomes)
    table = Table(title=f"{result.group}: {outcomes.held.sum()} of {n} held -> {result.path}")
    table.add_column("outcome")
    table.add_column("trials", justify="right")
    table.add_column("share", justify="right")
    for name, count in outcomes.reasons().items():
        table.add_row(name.replace("_", " "), f"{count:,}", f"{count / max(n, 1):.1%}")
    console.print(table)
    parts = "from cache" if result.decomposition_cached else f"{result.decomposition_seconds:.1f}s"
    console.print(
        f"object: {result.mass * 1000:.4g} g ({result.density:,.0f} kg/m^3, {result.mass_from}); "
        f"convex parts: {result.num_parts} ({parts})"
    )
    if result.resumed:
        console.print(f"resumed: {result.resumed} trials read from the checkpoint")
    for note in result.notes:
        console.print(f"note: {note}")
    console.print(
        f"speed: {result.trials_per_second:.0f} trials/s, {result.steps_per_second:,.0f} steps/s"
    )
    console.print("time: " + "  ".join(f"{k} {v:.2f}s" for k, v in result.timings.items()))


from grasptune.batch.commands import register as register_batch  # noqa: E402
from grasptune.evaluation.commands import register as register_evaluation  # noqa: E402
from grasptune.export.commands import register as register_export  # noqa: E402
from grasptune.learn.commands import register as register_learning  # noqa: E402
from grasptune.plan.commands import register as register_plan  # noqa: E402
from grasptune.reconstruct.commands import register  # noqa: E402
from grasptune.report.commands import register as register_report  # noqa: E402
from grasptune.workflow.commands import register as register_run  # noqa: E402

register(app)
register_learning(app)
register_evaluation(app)
register_plan(app)
register_run(app)
register_batch(app)
register_export(app)
register_report(app)


def _import_held(args: list[str]) -> None:
    """Import trimesh with Ctrl-C held (:func:`grasptune.console.interrupts_held`) before a
    command runs: its imports catch ``BaseException``, so an interrupt there was lost (the
    command ran on) and could leave trimesh without scipy or networkx. Skipped for help."""
    if not args or any(a in ("--help", "-h", "--version") for a in args):
        return
    from grasptune.console import interrupts_held

    with interrupts_held():
        import trimesh  # noqa: F401


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; returns the exit status (used by tests as ``main([...])``).

    Every error is one ``grasptune: error:`` line: the package's (status 2) and the command
    line's own (an unknown option, a value that is not a number: Typer's usage errors, status 2,
    with the command whose ``--help`` lists the options).
    """
    from grasptune.interrupts import forget_reports, interrupted, reported

    forget_reports()  # this command's, not an earlier main()'s in the same process
    try:
        _import_held(sys.argv[1:] if argv is None else argv)
        status = app(args=argv, prog_name="grasptune", standalone_mode=False)
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    except GrasptuneError as exc:
        print(f"grasptune: error: {exc}", file=sys.stderr)
        return 2
    except typer.TyperException as exc:  # usage errors of the command line
        context = getattr(exc, "ctx", None)
        command = context.command_path if context is not None else "grasptune"
        print(f"grasptune: error: {exc.format_message()} (see {command} --help)", file=sys.stderr)
        return exc.exit_code
    except (typer.Abort, KeyboardInterrupt):  # before a command's own handling (start-up)
        return _interrupted()
    except Exception:
        if not interrupted():
            raise
        # Ctrl-C broke an import (a C extension's "initialization failed") or a library
        # caught it and failed later: the interrupt is what happened.
        return _interrupted()
    status = status if isinstance(status, int) else 0
    if status == 130 and not reported():  # Typer's silent 130 for an interrupt
        return _interrupted()
    if status == 0 and interrupted():  # a library swallowed the interrupt; the work is done
        return _interrupted("after the command had finished (its output is complete)")
    return status


def _interrupted(when: str = "") -> int:
    """Say that Ctrl-C ended the command (``when``: more of it) and give its exit status."""
    print(f"grasptune: interrupted {when}".rstrip(), file=sys.stderr)
    return 130


def entry_point() -> None:
    """Console-script entry point: runs the command, then ends the process without the
    interpreter's teardown where nothing needs it (:func:`grasptune.shutdown.exit_process`)."""
    from grasptune.shutdown import exit_process

    exit_process(main())
