"""The pipeline's stages as plain functions on files (the CLI calls these)."""

from __future__ import annotations

import contextlib
import dataclasses
import numbers
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from grasptune import defaults
from grasptune.constants import CONTACT_MODELS, MASS_RANGE, MAX_LABELLED_FRICTION
from grasptune.errors import GrasptuneError
from grasptune.io.mesh import check_units
from grasptune.io.paths import check_output_path, folder_writable  # noqa: F401 (re-exported)

METHODS = ("orientation", "antipodal")


class StepTimer:
    """Wall time of named steps, seconds: ``with timer("load"): ...``."""

    def __init__(self) -> None:
        self.steps: dict[str, float] = {}

    @contextlib.contextmanager
    def __call__(self, name: str) -> Iterator[None]:
        start = time.perf_counter()
        try:
            yield
        finally:
            self.steps[name] = self.steps.get(name, 0.0) + time.perf_counter() - start


@dataclass(frozen=True)
class GenerateConfig:
    """Everything that decides the grasps of ``generate`` (stored with the dataset)."""

    gripper: str = defaults.GRIPPER
    method: str = defaults.METHOD
    num_grasps: int = defaults.NUM_GRASPS
    seed: int = defaults.SEED
    spacing: float = defaults.SPACING
    region_points: int = defaults.REGION_POINTS
    units: str = defaults.MESH_UNITS
    num_directions: int = defaults.NUM_DIRECTIONS
    num_rolls: int = defaults.NUM_ROLLS
    dedup_distance: float = defaults.DEDUP_DISTANCE
    dedup_angle_deg: float = defaults.DEDUP_ANGLE_DEG
    max_friction: float = defaults.MAX_FRICTION
    """Keep grasps force-closed at this μ or less (PointNetGPD's sweep tops at 2.0; a
    reconstruction's sidecar recommends 1.6, see :func:`sidecar_max_friction`)."""
    normal_radius: float = defaults.NORMAL_RADIUS
    """Contact normals are the mean surface normal within this radius, m (0: the triangle's)."""
    contact_model: str = defaults.CONTACT_MODEL
    """``pads`` (where the pads first touch) or ``centre-line`` (Dex-Net's contacts)."""
    mass: float | None = None
    """The object's mass, kg, stored with the dataset (``/object`` attribute ``mass``), where
    ``simulate``, ``finetune`` and ``evaluate`` read it; None: unknown (they fall back to a
    density)."""
    observed_only: bool = defaults.OBSERVED_ONLY
    """On a reconstruction (a mesh with a ``.reconstruction.json`` sidecar that names an
    observation file), keep only grasps whose both contacts rest on surface a camera saw
    (:mod:`grasptune.reconstruct.observed`); no effect on any other mesh. False:
    ``--any-surface``."""

    def __post_init__(self) -> None:
        """Check every option, naming it as the command line does (lengths in mm there)."""
        if self.method not in METHODS:
            raise GrasptuneError(
                f"unknown method '{self.method}'; use one of: {', '.join(METHODS)}"
            )
        _within("num_grasps", self.num_grasps, 1, 1_000_000, integer=True)
        _within("region_points", self.region_points, 1, 10_000, integer=True)
        _within("seed", self.seed, 0, 2**63 - 1, integer=True)
        _within("spacing", self.spacing, 0.5, 20.0, "mm")
        _within("dedup_distance", self.dedup_distance, 0.01, 50.0, "mm")
        _within("dedup_angle_deg", self.dedup_angle_deg, 0.01, 90.0, "degrees")
        _within("num_directions", self.num_directions, 1, 65_536, integer=True)
        _within("num_rolls", self.num_rolls, 2, 1024, integer=True)
        _within("max_friction", self.max_friction, 0.05, MAX_LABELLED_FRICTION)
        _within("normal_radius", self.normal_radius, 0.0, 10.0, "mm")
        check_units(self.units)
        if self.contact_model not in CONTACT_MODELS:
            raise GrasptuneError(
                f"unknown --contacts '{self.contact_model}'; use one of: "
                + ", ".join(CONTACT_MODELS)
            )
        if self.mass is not None:
            _within("mass", self.mass, *MASS_RANGE, "kg")
        if self.num_rolls % 2:
            raise GrasptuneError(
                f"--rolls must be even (so the set holds each grasp's 180° flip), got "
                f"{self.num_rolls}"
            )
        if self.num_directions * self.num_rolls > 1 << 21:
            raise GrasptuneError(
                f"--directions x --rolls is {self.num_directions * self.num_rolls:,} orientations; "
                f"at most {1 << 21:,} are supported"
            )


#: Command-line options of the :class:`GenerateConfig` fields whose names differ.
_OPTION_OF = {
    "num_directions": "--directions",
    "num_rolls": "--rolls",
    "dedup_angle_deg": "--dedup-angle",
}


def _within(
    field: str, value, low: float, high: float, unit: str = "", *, integer: bool = False
) -> None:
    """Refuse a value of ``field`` that is not a number (a whole one with ``integer``), or that
    lies outside [low, high], naming the field and its command-line option. Lengths in ``mm``
    are given in metres and compared, and shown, in millimetres (as the options take them)."""
    option = _OPTION_OF.get(field, "--" + field.replace("_", "-"))
    name = f"{option} ({field})"
    kind = numbers.Integral if integer else numbers.Real
    if isinstance(value, bool) or not isinstance(value, kind):
        what = "a whole number" if integer else "a number"
        raise GrasptuneError(f"{name} must be {what}, got {value!r}")
    shown = float(value) * 1000 if unit == "mm" else value
    if not (np.isfinite(float(shown)) and low <= shown <= high):
        unit = f" {unit}" if unit else ""

        def show(number: float) -> str:
            return f"{int(number):,}" if float(number).is_integer() else f"{float(number):g}"

        raise GrasptuneError(
            f"{name} must be between {show(low)} and {show(high)}{unit}, got {show(shown)}{unit}"
        )


@dataclass(frozen=True)
class GenerateResult:
    """What ``generate`` did: counts, timings and where it wrote."""

    out: Path
    object_name: str
    notes: tuple[str, ...]
    funnel: dict
    timings: dict
    min_friction: np.ndarray
    exhausted: bool


def sidecar_max_friction(object_path: str | Path) -> float | None:
    """The friction limit a reconstruction recommends for its mesh, or None.

    ``grasptune reconstruct`` writes ``<mesh>.reconstruction.json`` beside the mesh with
    ``grasp_generation.max_friction`` (normals of a fused surface are a few degrees off, so grasps
    that need friction near 2 often fail on the real object). A sidecar that cannot be read or
    holds no usable value is an error, not silently ignored.
    """
    import json

    from grasptune.reconstruct.observed import sidecar_path

    side = sidecar_path(object_path)
    if not side.is_file():
        return None
    try:
        value = json.loads(side.read_text())["grasp_generation"]["max_friction"]
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise GrasptuneError(
            f"{side} has no readable grasp_generation.max_friction ({error}); fix or remove it, "
            "or pass --max-friction"
        ) from None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise GrasptuneError(
            f"{side}: grasp_generation.max_friction must be a number, got {value!r}"
        )
    return float(value)


def default_max_friction(object_path: str | Path) -> tuple[float, bool]:
    """``generate``'s friction limit when none is given: a reconstruction's advice, else 2.0.

    Returns:
        the limit, and whether it came from the reconstruction's sidecar.
    """
    advised = sidecar_max_friction(object_path)
    if advised is None:
        return defaults.MAX_FRICTION, False
    return advised, True


def sidecar_observation(object_path: str | Path):
    """The observed surface a reconstruction's sidecar names, or None (not a reconstruction).

    A sidecar without an ``observation`` entry (written before grasptune recorded one) gives
    None as well: such a mesh is generated on without the check (``generate`` adds a note). A
    named file that is missing, unreadable or made for another mesh is an error.
    """
    import json

    from grasptune.reconstruct.observed import read_observation, sidecar_path

    side = sidecar_path(object_path)
    if not side.is_file():
        return None
    try:
        entry = json.loads(side.read_text()).get("observation")
    except (OSError, ValueError, AttributeError) as error:
        raise GrasptuneError(f"cannot read {side} ({error}); fix or remove it") from None
    if entry is None:
        return None
    if not isinstance(entry, dict) or not isinstance(entry.get("file"), str):
        raise GrasptuneError(
            f"{side}: observation must name its file as observation.file, got {entry!r}"
        )
    return read_observation(side.parent / entry["file"], object_path)


def generate(
    object_path: str | Path,
    out: str | Path,
    config: GenerateConfig,
    progress: Callable[[int, int], None] | None = None,
    overwrite: bool = False,
    *,
    recorded_as: tuple[str, str] | None = None,
) -> GenerateResult:
    """Generate grasps for one object and write them as a new dataset file.

    An existing ``out`` is replaced only with ``overwrite`` (it may hold later stages' results).
    ``out`` is locked while it is made (:func:`grasptune.locking.exclusive`): a second writer
    of the same path fails at once. ``recorded_as``: the (object file, gripper) the dataset
    names as its sources instead of ``object_path`` and ``config.gripper`` (a batch worker reads
    temporary copies of the driver's files).
    """
    from grasptune.locking import exclusive

    start = time.perf_counter()
    out = check_output_path(out, overwrite)
    with exclusive(out, "grasptune generate"):
        check_output_path(out, overwrite)  # again under the lock: a writer may have just finished
        return _generate(object_path, out, config, progress, start, recorded_as)


def _generate(
    object_path: str | Path,
    out: Path,
    config: GenerateConfig,
    progress: Callable[[int, int], None] | None,
    start: float,
    recorded_as: tuple[str, str] | None = None,
) -> GenerateResult:
    """:func:`generate`'s work, with ``out`` checked and locked."""
    from grasptune.io.dataset import write_generation
    from grasptune.io.mesh import load_object
    from grasptune.reconstruct.observed import sidecar_path

    timer = StepTimer()
    with timer("load"):
        obj = load_object(object_path, units=config.units)
        observed = sidecar_observation(object_path) if config.observed_only else None
    notes = obj.notes
    if config.observed_only and observed is None and sidecar_path(object_path).is_file():
        notes += ("the reconstruction records no observed surface (made by an older grasptune): "
                  "contacts were not checked against what the cameras saw",)  # fmt: skip
    if observed is not None and obj.unit_scale != 1.0:
        raise GrasptuneError(
            f"{object_path} is a reconstruction in metres; it cannot be read in other units "
            f"(--units {config.units})"
        )
    mass = config.mass if config.mass is not None else obj.mass  # a URDF's mass
    if mass is not None:
        from grasptune.sim.scene import check_mass

        volume = float(abs(obj.mesh.volume)) if obj.watertight else None
        check_mass(mass, volume)  # before the work, not at simulate
    made = sample_grasps(obj, config, progress, observed=observed, timer=timer, start=start)
    if recorded_as is not None:
        obj = dataclasses.replace(obj, source=recorded_as[0])
        made.record.config["gripper"] = recorded_as[1]
    with timer("write"):
        try:
            write_generation(
                out, obj, made.gripper, made.grasps, made.regions, made.record, mass=mass
            )
        except OSError as exc:
            raise GrasptuneError(f"cannot write {out}: {exc.strerror or exc}") from None
    timings = dict(timer.steps)
    timings["total"] = time.perf_counter() - start
    return GenerateResult(
        out=out,
        object_name=obj.name,
        notes=notes,
        funnel=made.funnel,
        timings=timings,
        min_friction=made.grasps.min_friction,
        exhausted=made.exhausted,
    )


@dataclass(frozen=True)
class GeneratedGrasps:
    """One object's grasps in memory (what ``generate`` writes).

    Attributes:
        object: the checked object (its mesh, metres, object frame).
        gripper: the hand.
        grasps: N grasps (poses, widths, contacts, normals, μ), object frame, metres.
        regions: their closing regions (points in each grasp frame, metres).
        funnel: candidates kept and dropped at each filter.
        exhausted: the sampler ran out of candidates before ``num_grasps``.
        record: the settings and timings the dataset records.
    """

    object: Any
    gripper: Any
    grasps: Any
    regions: Any
    funnel: dict
    exhausted: bool
    record: Any

    def __len__(self) -> int:
        return len(self.grasps.poses)


def sample_grasps(
    obj,
    config: GenerateConfig,
    progress: Callable[[int, int], None] | None = None,
    *,
    observed=None,
    timer: StepTimer | None = None,
    start: float | None = None,
) -> GeneratedGrasps:
    """Sample, filter and de-duplicate one object's grasps and cut their closing regions.

    Args:
        obj: a checked :class:`grasptune.io.mesh.ObjectModel`.
        config: the settings (its ``units`` and ``observed_only`` apply to loading, not here).
        progress: called with (grasps found, grasps wanted).
        observed: the reconstruction's observed surface, or None.
        timer: records the steps' times (a new one by default).
        start: when the whole command started (``time.perf_counter``), for the record.

    Raises:
        GrasptuneError: when no grasp fits the object.
    """
    from grasptune.geometry.closing_region import closing_regions
    from grasptune.gripper import load_gripper
    from grasptune.io.dataset import GenerationRecord
    from grasptune.samplers.antipodal import AntipodalOptions, sample_antipodal_grasps
    from grasptune.samplers.candidates import DENSE_SPACING, SamplerContext, SamplingOptions
    from grasptune.samplers.orientation import OrientationOptions, sample_orientation_grasps

    timer = StepTimer() if timer is None else timer
    start = time.perf_counter() if start is None else start
    gripper = load_gripper(config.gripper)
    sampling = SamplingOptions(
        spacing=config.spacing,
        max_friction=config.max_friction,
        dedup_distance=config.dedup_distance,
        dedup_angle=float(np.deg2rad(config.dedup_angle_deg)),
        normal_radius=config.normal_radius,
        contact_model=config.contact_model,
    )
    orientation = OrientationOptions(
        num_directions=config.num_directions,
        num_rolls=config.num_rolls,
        normal_filter_friction=config.max_friction,
    )
    antipodal = AntipodalOptions()
    surface_rng, sampler_rng, region_rng = (
        np.random.default_rng(s) for s in np.random.SeedSequence(config.seed).spawn(3)
    )
    with timer("surface"):
        context = SamplerContext(obj.mesh, gripper, sampling, surface_rng, observed)
    with timer("sample"):
        if config.method == "orientation":
            result = sample_orientation_grasps(
                context, config.num_grasps, sampler_rng, orientation, progress
            )
        else:
            result = sample_antipodal_grasps(
                context, config.num_grasps, sampler_rng, antipodal, progress
            )
    grasps = result.grasps
    if len(grasps) == 0:
        raise GrasptuneError(
            f"no grasp of gripper '{gripper.name}' (opening {gripper.max_opening * 1000:.0f} mm) "
            f"spans {obj.name} without collision and with force closure at mu <= "
            f"{sampling.max_friction:g} (object extents "
            f"{', '.join(f'{e * 1000:.0f}' for e in obj.extents)} mm)"
            + (
                ", with both contacts on surface the cameras saw (--any-surface drops that check)"
                if observed is not None
                else ""
            )
        )
    with timer("closing_regions"):
        regions = closing_regions(
            context.dense,
            grasps.rotations,
            grasps.origins,
            gripper.boxes().closing_region,
            config.region_points,
            region_rng,
        )
    record_config = {
        **config.__dict__,
        "sampling": sampling.to_dict(),
        "orientation": orientation.to_dict() if config.method == "orientation" else None,
        "antipodal": antipodal.to_dict() if config.method == "antipodal" else None,
        "region_spacing": DENSE_SPACING,
        "surface_points": len(context.surface.points),
        "observation": observed.to_dict() if observed is not None else None,
    }
    record = GenerationRecord(
        method=config.method,
        seed=config.seed,
        config=record_config,
        funnel=result.funnel.to_dict(),
        timings=dict(timer.steps),
        started=start,
    )
    return GeneratedGrasps(
        object=obj,
        gripper=gripper,
        grasps=grasps,
        regions=regions,
        funnel=result.funnel.to_dict(),
        exhausted=result.exhausted,
        record=record,
    )
