"""Capture plan: where the camera goes to see the whole object, as a robot arm would take it.

World frame: metres, z up, the table top is horizontal and the object stands on it; ``target``
is the point every camera looks at (the object's centre). The plan puts N cameras on a sphere of
radius ``distance`` around the target, over the upper hemisphere between two elevations, spread by
a Fibonacci lattice on that band (equal area per view: z = sin(elevation) uniform, azimuth stepped
by the golden angle), each looking at the target with the image's "up" towards +z.

**Distance rule.** Either the camera's measured depth to the object centre is kept as the radius
(``--object-distance``, what an arm does after a first look), or, when the object's size (the
diameter of a sphere holding it) is known, the radius is chosen so that this sphere fills
``fill`` of the narrower field of view: a sphere of radius ρ at distance r subtends a half-angle
asin(ρ / r), so r = ρ / sin(fill · fov_min / 2). Either way the radius may not put the object
nearer than the sensor's minimum range: r − ρ ≥ min_range.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from grasptune import defaults
from grasptune.errors import GrasptuneError
from grasptune.sensing.camera import D435_COLOUR_640, Intrinsics, check_rigid, look_at

PLAN_FORMAT = "grasptune-capture-plan"
PLAN_VERSION = 1

#: Default share of the narrower field of view that the object's bounding sphere fills.
DEFAULT_FILL = defaults.CAPTURE_FILL

#: Elevation band of the views, degrees above the table plane
#: (:data:`grasptune.defaults.CAPTURE_ELEVATION_DEG`).
DEFAULT_ELEVATION = defaults.CAPTURE_ELEVATION_DEG

#: Azimuth step of the Fibonacci lattice: the golden angle, π (3 − √5) radians.
GOLDEN_ANGLE = float(np.pi * (3.0 - np.sqrt(5.0)))


@dataclass(frozen=True)
class CapturePlan:
    """Camera poses to visit.

    Attributes:
        intrinsics: the camera that takes the views.
        camera_to_world: (N, 4, 4) float64 poses, OpenCV camera frame, metres, world frame.
        target: (3,) float64, the point every camera looks at, metres, world frame.
        distance: camera-to-target distance, metres.
        distance_rule: how the distance was chosen, one sentence.
        elevation_deg: (min, max) elevation band of the views, degrees.
    """

    intrinsics: Intrinsics
    camera_to_world: np.ndarray
    target: np.ndarray
    distance: float
    distance_rule: str
    elevation_deg: tuple[float, float] = field(default=DEFAULT_ELEVATION)

    def __post_init__(self) -> None:
        poses = np.asarray(self.camera_to_world, dtype=float)
        if poses.ndim != 3 or poses.shape[1:] != (4, 4) or len(poses) == 0:
            raise GrasptuneError(f"a capture plan needs (N, 4, 4) poses, got {poses.shape}")
        check_rigid(poses, "plan view")
        object.__setattr__(self, "camera_to_world", poses)
        object.__setattr__(self, "target", np.asarray(self.target, dtype=float).reshape(3))

    def __len__(self) -> int:
        return len(self.camera_to_world)

    def to_dict(self) -> dict:
        return {
            "format": PLAN_FORMAT,
            "version": PLAN_VERSION,
            "units": "m",
            "camera_convention": "opencv",
            "world": "z up, table top horizontal, cameras look at target",
            "intrinsics": self.intrinsics.to_dict(),
            "target": self.target.tolist(),
            "distance": float(self.distance),
            "distance_rule": self.distance_rule,
            "elevation_deg": list(self.elevation_deg),
            "views": [{"camera_to_world": pose.tolist()} for pose in self.camera_to_world],
        }


def fibonacci_hemisphere(count: int, min_elevation: float, max_elevation: float) -> np.ndarray:
    """Unit directions spread evenly over a band of the upper hemisphere.

    Args:
        count: number of directions, ≥ 1.
        min_elevation, max_elevation: band limits, radians above the xy plane, in [0, π/2].

    Returns:
        (count, 3) float64 unit vectors with elevation in [min_elevation, max_elevation].
    """
    i = np.arange(count) + 0.5
    z_lo, z_hi = np.sin(min_elevation), np.sin(max_elevation)
    z = z_lo + (z_hi - z_lo) * i / count  # uniform in z: equal area on the sphere
    radius = np.sqrt(1.0 - z**2)
    azimuth = GOLDEN_ANGLE * np.arange(count)
    return np.stack([radius * np.cos(azimuth), radius * np.sin(azimuth), z], axis=1)


def distance_to_fill(object_size: float, intrinsics: Intrinsics, fill: float) -> float:
    """Camera distance at which a sphere of diameter ``object_size`` (metres) fills ``fill``
    of the narrower field of view: ρ / sin(fill · fov_min / 2), metres."""
    half = 0.5 * fill * min(intrinsics.fov)
    return 0.5 * object_size / float(np.sin(half))


def plan_views(
    num_views: int = defaults.CAPTURE_VIEWS,
    *,
    object_distance: float | None = None,
    object_size: float | None = None,
    target=defaults.CAPTURE_TARGET,
    intrinsics: Intrinsics = D435_COLOUR_640,
    fill: float = DEFAULT_FILL,
    elevation_deg: tuple[float, float] = DEFAULT_ELEVATION,
    min_range: float = 0.2,
) -> CapturePlan:
    """Plan ``num_views`` camera poses around ``target`` (see the module's distance rule).

    Args:
        num_views: views, 1 to 1000.
        object_distance: measured camera-to-object-centre depth to keep as the radius, metres.
        object_size: diameter of a sphere holding the object, metres (radius by the fill rule).
        target: (3,) object centre, metres, world frame.
        intrinsics: the camera.
        fill: share of the narrower field of view the object fills, in (0, 1].
        elevation_deg: (min, max) elevation of the views, degrees in [0, 90).
        min_range: the sensor's minimum depth, metres.
    """
    if not (isinstance(num_views, int) and 1 <= num_views <= 1000):
        raise GrasptuneError(f"--views must be between 1 and 1000, got {num_views}")
    lo, hi = elevation_deg
    if not (0.0 <= lo <= hi < 90.0):
        raise GrasptuneError(
            f"elevations must satisfy 0 <= min <= max < 90 degrees, got {lo:g} and {hi:g}"
        )
    if not (0.0 < fill <= 1.0):
        raise GrasptuneError(f"--fill must be in (0, 1], got {fill:g}")
    target = np.asarray(target, dtype=float).reshape(3)
    if not np.isfinite(target).all():
        raise GrasptuneError(f"--target must be finite, got {target.tolist()}")
    if (object_distance is None) == (object_size is None):
        raise GrasptuneError(
            "give exactly one of --object-distance (the measured camera-to-object depth, m) "
            "or --object-size (the object's diameter, m)"
        )
    if object_size is not None:
        if not (np.isfinite(object_size) and 0.005 <= object_size <= 1.0):
            raise GrasptuneError(f"--object-size must be 0.005 to 1 m, got {object_size:g}")
        fitted = distance_to_fill(object_size, intrinsics, fill)
        distance = max(fitted, min_range + object_size / 2)
        rule = (
            f"object of {object_size * 1000:.0f} mm fills {fill:.0%} of the narrower field of "
            f"view at {fitted:.3f} m"
            + (
                ""
                if distance == fitted
                else f"; raised to the sensor's minimum range, {distance:.3f} m"
            )
        )
    else:
        if not (np.isfinite(object_distance) and min_range <= object_distance <= 3.0):
            raise GrasptuneError(
                f"--object-distance must be between the sensor's minimum range {min_range:g} m "
                f"and 3 m, got {object_distance:g}"
            )
        distance = float(object_distance)
        rule = f"measured object distance kept: {distance:.3f} m"
    directions = fibonacci_hemisphere(num_views, np.deg2rad(lo), np.deg2rad(hi))
    poses = look_at(target + distance * directions, target)
    return CapturePlan(intrinsics, poses, target, float(distance), rule, (float(lo), float(hi)))


def save_plan(plan: CapturePlan, path: str | Path) -> Path:
    """Write the plan as JSON (see :meth:`CapturePlan.to_dict`)."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(plan.to_dict(), indent=1))
    except OSError as exc:
        raise GrasptuneError(f"cannot write {path}: {exc.strerror or exc}") from None
    return path


def load_plan(path: str | Path) -> CapturePlan:
    """Read a plan written by :func:`save_plan`, with clear errors for anything else."""
    path = Path(path)
    if not path.is_file():
        raise GrasptuneError(f"capture plan not found: {path}")
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise GrasptuneError(f"cannot read the capture plan {path}: {exc}") from None
    if not isinstance(data, dict) or data.get("format") != PLAN_FORMAT:
        raise GrasptuneError(f"{path} is not a grasptune capture plan (format {PLAN_FORMAT})")
    if data.get("version") != PLAN_VERSION:
        raise GrasptuneError(
            f"{path}: capture plan version {data.get('version')} is not supported "
            f"(this grasptune reads version {PLAN_VERSION})"
        )
    try:
        intrinsics = Intrinsics(
            **{k: data["intrinsics"][k] for k in Intrinsics.__dataclass_fields__}
        )
        poses = np.array([v["camera_to_world"] for v in data["views"]], dtype=float)
        return CapturePlan(
            intrinsics,
            poses,
            np.array(data["target"], dtype=float),
            float(data["distance"]),
            str(data.get("distance_rule", "")),
            tuple(float(e) for e in data.get("elevation_deg", DEFAULT_ELEVATION)),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise GrasptuneError(
            f"{path}: malformed capture plan ({type(exc).__name__}: {exc})"
        ) from None
