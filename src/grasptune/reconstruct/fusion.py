"""Posed depth images to a watertight object mesh: TSDF fusion, then a closed clean-up.

1. **Table.** The capture's recorded table plane, else the dominant plane of the depth points
   (RANSAC, Open3D ``segment_plane``), its normal turned towards the cameras. Everything
   volumetric happens in a *table frame*: origin on the table under the object, z the normal.
2. **Crop.** Points within half the cameras' distance of the centre (horizontally) and higher
   above the table than ``object_threshold + 3 · crop_noise_b · z²`` (z: their depth; far table
   points are noisy) are bucketed in 1 cm cells (3 points make a cell occupied); the 26-connected
   group of cells nearest the centre is the object, and its bounds plus ``margin`` are the volume
   fused (the table and anything else in view are left out).
3. **Fusion.** Open3D's ``VoxelBlockGrid`` TSDF integration (CPU) with *every* block of that
   volume allocated, so that each view also writes "free" (+1) into the voxels it sees in front
   of its surface beyond the truncation distance: space carving for free.
4. **Closing.** A voxel no view has written is solid: every camera saw it behind a surface, or
   not at all (the underside of the object, pockets hidden from every view). The field is the
   TSDF where written and −1 elsewhere; it is extruded down to the table from
   ``table_clearance`` (the table's own noisy surface must not become part of the object) and
   intersected with the half-space above the table, which gives the object a flat base exactly
   on the table plane. This field is closed by construction, so no hole is left to fill (unlike
   Poisson reconstruction, which bulges into unseen regions and is trimmed open again, or hole
   filling on the extracted surface, which fails on large gaps such as the hidden base).
5. **Surface.** Marching tetrahedra (:mod:`grasptune.reconstruct.contour`): a closed manifold.
   The largest-volume component is kept (floating noise and inner cavities go), smoothed, and
   subdivided until no edge is longer than ``max_edge``: a uniform density at or above what
   grasp sampling needs. Smoothing is umbrella (Laplacian) smoothing, 10 passes of λ = 0.5, by
   default: grasp generation takes each contact's *face* normal, and marching tetrahedra on a
   noisy field leave facets whose normals are several degrees off; this filter brings them
   closer to the object's than Taubin's does (figures: ``docs/reconstruction.md``). The volume
   is restored after each pass (trimesh's volume constraint:
   a scaling about the centre of mass), so the filter's shrinkage does not add up. Taubin's
   λ|μ filter (shrink-free by design, but it keeps more of the facets) is
   ``smoothing_filter="taubin"``.

6. **Observation.** What the surface was measured from is kept beside it: the depth points
   inside the fused box and above the table clearance, averaged per 1 mm cell, with the plane
   fitted around each, and every vertex's distance to them
   (:func:`observation_cloud`, :mod:`grasptune.reconstruct.observed`): the surface that step 4
   closed without a measurement (the base, filled overhangs) lies far from every point, and
   grasp generation keeps fingers off it.

7. **Frame check.** Every frame's depth is compared with the fused surface seen from its pose
   (:func:`frame_residuals`); a frame far off it, for its distance's depth noise, has a wrong
   pose and carves the object, so the object is fused again without such frames (:func:`fuse`).

The mesh comes out in the capture's world frame, metres.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from grasptune import defaults
from grasptune.errors import GrasptuneError
from grasptune.extras import require
from grasptune.geometry.plane import Plane
from grasptune.reconstruct.capture import Capture, load_depth
from grasptune.reconstruct.observed import OBSERVED_RADIUS, ObservedSurface, observation_normals
from grasptune.sensing.camera import (
    MAX_METRES,
    MIN_MEDIAN_DEPTH,
    back_project,
    invert_rigid,
    pixel_rays,
    project,
)

#: Pixel stride when sampling depth points for the table plane and the crop.
POINT_STRIDE = 3

#: Cell size of the crop's connected-group search, metres.
CROP_CELL = 0.01

#: Points a crop cell needs to count as occupied.
MIN_CELL_POINTS = 3

#: The object is looked for within this share of the camera distance of the centre.
CROP_RADIUS_SHARE = 0.5

#: Mesh smoothing filters of the clean-up (``FusionConfig.smoothing_filter``).
SMOOTHING_FILTERS = ("laplacian", "taubin")

#: A RANSAC plane must hold at least this share of the sampled points to be the table.
MIN_TABLE_SHARE = 0.15

#: Cell of the observation cloud (:func:`observation_cloud`): the depth points in each cell of
#: this edge are replaced by their mean, metres (finer than the 1.5 mm voxels and the 2 mm
#: edges of the mesh, coarse enough to keep 32 views to a few hundred thousand points).
OBSERVATION_CELL = 0.001


@dataclass(frozen=True)
class FusionConfig:
    """Options of :func:`fuse` (lengths in metres).

    Attributes:
        voxel_size: TSDF voxel edge.
        trunc_voxels: TSDF truncation distance, in voxels.
        object_threshold: depth points this far above the table belong to the object (crop).
        crop_noise_b: b of a conservative σ(z) = b z² (1/m) raising that threshold with depth.
        table_clearance: below this height the object is extruded down to the table.
        margin: space fused around the object's points.
        depth_max: farther depth is ignored.
        max_edge: no edge of the output mesh is longer.
        smoothing_iterations: smoothing passes (0: none).
        smoothing_filter: ``"laplacian"`` (umbrella, λ = 0.5) or ``"taubin"`` (λ = 0.5,
            μ = −0.53).
        ransac_threshold: inlier distance of the table-plane RANSAC.
        seed: RANSAC seed.
        max_voxels: the fused volume may hold at most this many voxels.
    """

    voxel_size: float = defaults.VOXEL_SIZE
    crop_noise_b: float = 0.006
    trunc_voxels: float = defaults.TRUNC_VOXELS
    object_threshold: float = 0.006
    table_clearance: float = 0.004
    margin: float = 0.02
    depth_max: float = 3.0
    max_edge: float = defaults.MAX_EDGE
    smoothing_iterations: int = defaults.SMOOTHING_ITERATIONS
    smoothing_filter: str = defaults.SMOOTHING_FILTER
    ransac_threshold: float = 0.004
    seed: int = defaults.SEED
    max_voxels: int = 30_000_000

    def __post_init__(self) -> None:
        checks = {
            "--voxel-size": (self.voxel_size * 1000, 0.2, 20.0, "mm"),
            "--trunc-voxels": (self.trunc_voxels, 1.0, 20.0, "voxels"),
            "--max-edge": (self.max_edge * 1000, 0.2, 50.0, "mm"),
            "--smoothing": (self.smoothing_iterations, 0, 200, "passes"),
        }
        if self.smoothing_filter not in SMOOTHING_FILTERS:
            raise GrasptuneError(
                f"--smoothing-filter must be one of {', '.join(SMOOTHING_FILTERS)}, "
                f"got '{self.smoothing_filter}'"
            )
        for option, (value, low, high, unit) in checks.items():
            if not (np.isfinite(value) and low <= value <= high):
                raise GrasptuneError(
                    f"{option} must be between {low:g} and {high:g} {unit}, got {value:g}"
                )

    @property
    def trunc(self) -> float:
        """Truncation distance, metres."""
        return self.trunc_voxels * self.voxel_size

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class Reconstruction:
    """A fused object.

    Attributes:
        vertices: (V, 3) float64, metres, the capture's world frame.
        faces: (F, 3) int64, outward winding; the surface is closed.
        table: the table plane used, world frame.
        world_from_table: (4, 4) the table frame in the world.
        volume_bounds: (2, 3) the fused box, metres, table frame.
        frames: views integrated.
        notes: what was found or decided, one sentence each.
        timings: seconds per step.
        observations: (P, 3) float32, metres, world frame: the depth points that fell on the
            object (:func:`observation_cloud`), what the surface was actually measured from.
        observation_normals: (P, 3) float32, the plane fitted around each observation
            (:func:`grasptune.reconstruct.observed.observation_normals`).
        vertex_observation: (V,) float32, metres: each vertex's distance to the nearest of
            ``observations`` (small where a camera saw the surface; large on surface inferred
            by the closing, e.g. under an overhang or on the base).
        frames_left_out: the capture's frames not fused, their depth far from the surface the
            others fuse (:func:`fuse`).
    """

    vertices: np.ndarray
    faces: np.ndarray
    table: Plane
    world_from_table: np.ndarray
    volume_bounds: np.ndarray
    frames: int
    notes: tuple[str, ...] = ()
    timings: dict = field(default_factory=dict)
    observations: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.float32))
    observation_normals: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.float32))
    vertex_observation: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))
    frames_left_out: tuple[int, ...] = ()

    def mesh(self):
        """The surface as a ``trimesh.Trimesh`` (not re-processed)."""
        import trimesh

        return trimesh.Trimesh(self.vertices, self.faces, process=False)


def table_frame(plane: Plane, centre: np.ndarray) -> np.ndarray:
    """(4, 4) world-from-table transform: origin at ``centre`` (3,) dropped onto the plane,
    z along the plane's normal, x along the world x axis projected on the plane (or y)."""
    z = plane.normal / np.linalg.norm(plane.normal)
    ref = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = ref - z * (ref @ z)
    x /= np.linalg.norm(x)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2] = x, np.cross(z, x), z
    pose[:3, 3] = centre - z * plane.height(centre[None])[0]
    return pose


def find_table(points: np.ndarray, eyes: np.ndarray, config: FusionConfig) -> Plane:
    """The dominant plane of (N, 3) world points, normal towards the (M, 3) camera centres."""
    o3d = require("open3d", "reconstruct")

    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    o3d.utility.random.seed(config.seed)
    model, inliers = cloud.segment_plane(config.ransac_threshold, 3, 1000)
    if len(inliers) < MIN_TABLE_SHARE * len(points):
        raise GrasptuneError(
            f"no table plane found: the best plane holds only {len(inliers) / len(points):.0%} "
            f"of the depth points (at least {MIN_TABLE_SHARE:.0%} needed); record the table "
            'in the capture\'s JSON as "table": {"point": [...], "normal": [...]}, or check the '
            "camera poses: camera-to-world, metres, of the optical frame (camera_convention "
            "opencv: x right, y down, z forward; opengl: y up, z backward)"
        )
    normal = np.asarray(model[:3], dtype=float)
    norm = np.linalg.norm(normal)
    normal /= norm
    point = -model[3] / norm * normal
    plane = Plane(point, normal)
    if np.mean(plane.height(eyes)) < 0:
        plane = Plane(point, -normal)
    return plane


#: Another group above the table is named in a note when it holds at least this share of the
#: object's points.
OTHER_GROUP_SHARE = 0.05


def crop_object(
    heights_points: np.ndarray, depths: np.ndarray, radius: float, config: FusionConfig
) -> tuple[np.ndarray, list[np.ndarray]]:
    """Bounds (2, 3) of the connected group of points above the table nearest its origin, and
    the bounds of the other groups holding at least :data:`OTHER_GROUP_SHARE` of its points.

    Args:
        heights_points: (N, 3) float points in the table frame (z = height), metres.
        depths: (N,) float, each point's depth in its own view, metres.
        radius: only points this near the origin horizontally count, metres.
    """
    from scipy import ndimage

    threshold = config.object_threshold + 3.0 * config.crop_noise_b * depths**2
    near = np.hypot(heights_points[:, 0], heights_points[:, 1]) < radius
    above = heights_points[near & (heights_points[:, 2] > threshold)]
    if len(above) < 20:
        raise GrasptuneError(
            f"nothing stands on the table in any view: no depth point is more than "
            f"{config.object_threshold * 1000:.0f} mm above the table plane (is the object in "
            "view and the table plane right?)"
        )
    cells = np.floor(above / CROP_CELL).astype(np.int64)
    lo = cells.min(axis=0)
    cells -= lo
    dims = cells.max(axis=0) + 1
    if np.prod(dims) > 50_000_000:
        raise GrasptuneError(
            f"the points above the table span {dims * CROP_CELL} m: far larger than a hand-held "
            "object; is the table plane right?"
        )
    # A cell holds the object only with a few points: lone noisy points do not bridge groups.
    keys = np.ravel_multi_index(tuple(cells.T), dims)
    occupied = (np.bincount(keys, minlength=int(np.prod(dims))) >= MIN_CELL_POINTS).reshape(dims)
    if not occupied.any():
        occupied[tuple(cells.T)] = True
    labels, _ = ndimage.label(occupied, structure=np.ones((3, 3, 3)))
    point_labels = labels[tuple(cells.T)]
    centre_cell = -lo  # the cell holding the table frame's origin column
    horizontal = np.hypot(*(cells[:, :2] - centre_cell[:2]).T)
    horizontal[point_labels == 0] = np.inf
    main = point_labels[np.argmin(horizontal)]
    chosen = above[point_labels == main]
    sizes = np.bincount(point_labels)
    others = [
        np.stack([above[point_labels == g].min(axis=0), above[point_labels == g].max(axis=0)])
        for g in np.flatnonzero(sizes >= OTHER_GROUP_SHARE * len(chosen))
        if g not in (0, main)
    ]
    return np.stack([chosen.min(axis=0), chosen.max(axis=0)]), others


def _crop_notes(box: np.ndarray, others: list[np.ndarray], radius: float) -> list[str]:
    """Notes on an object that reaches the crop radius (it may be cut) and on the other groups
    above the table that were left out. Bounds in the table frame, metres."""
    notes = []
    if np.abs(box[:, :2]).max() > radius - 2 * CROP_CELL:
        notes.append(
            f"the object reaches the edge of the crop ({radius * 1000:.0f} mm around the "
            "target, half the camera distance): it may be cut; capture it from farther away"
        )
    for other in sorted(others, key=lambda b: -np.prod(b[1] - b[0]))[:3]:
        size = " x ".join(f"{v * 1000:.0f}" for v in other[1] - other[0])
        centre = np.round((other[0] + other[1]) / 2, 3).tolist()
        notes.append(
            f"left out another group above the table, {size} mm, at {centre} m (table frame): "
            "only the object nearest the target is reconstructed"
        )
    return notes


def _sample_points(capture: Capture, depths: list[np.ndarray]):
    """World points (N, 3) float64 of every ``POINT_STRIDE``-th pixel of every frame, and
    their depths (N,), metres."""
    k = capture.intrinsics
    parts, z = [], []
    for depth, pose in zip(depths, capture.camera_to_world):
        sub = np.zeros_like(depth)
        sub[::POINT_STRIDE, ::POINT_STRIDE] = depth[::POINT_STRIDE, ::POINT_STRIDE]
        parts.append(back_project(sub, k, pose))
        z.append(sub[sub > 0])
    return np.concatenate(parts), np.concatenate(z).astype(np.float64)


def integrate_tsdf(
    capture: Capture,
    depths: list[np.ndarray],
    world_from_table: np.ndarray,
    bounds: np.ndarray,
    config: FusionConfig,
    progress: Callable[[int, int], None] | None = None,
):
    """TSDF of the box ``bounds`` (2, 3) metres, table frame, on the grid ``voxel_size · ijk``.

    Returns (tsdf (X, Y, Z) float32 in [-1, 1], weight (X, Y, Z) float32, origin index (3,) int).
    """
    o3d = require("open3d", "reconstruct")
    o3c = require("open3d.core", "reconstruct")

    v = config.voxel_size
    res = 8
    lo_index = np.floor(bounds[0] / v).astype(np.int64)
    hi_index = np.ceil(bounds[1] / v).astype(np.int64)
    dims = hi_index - lo_index + 1
    if np.prod(dims) > config.max_voxels:
        raise GrasptuneError(
            f"the object's box of {np.round((bounds[1] - bounds[0]) * 1000)} mm needs "
            f"{int(np.prod(dims)):,} voxels of {v * 1000:g} mm (at most {config.max_voxels:,}); "
            "raise --voxel-size"
        )
    block_lo = np.floor_divide(lo_index, res)
    block_hi = np.floor_divide(hi_index, res)
    blocks = np.stack(
        np.meshgrid(*[np.arange(a, b + 1) for a, b in zip(block_lo, block_hi)], indexing="ij"),
        axis=-1,
    ).reshape(-1, 3)
    grid = o3d.t.geometry.VoxelBlockGrid(
        ("tsdf", "weight"),
        (o3c.float32, o3c.float32),
        ((1), (1)),
        v,
        res,
        len(blocks) + 16,
        o3c.Device("CPU:0"),
    )
    keys = o3c.Tensor(blocks.astype(np.int32))
    grid.hashmap().activate(keys)
    intrinsic = o3c.Tensor(capture.intrinsics.matrix, o3c.float64)
    table_to_camera = invert_rigid(capture.camera_to_world) @ world_from_table  # (N, 4, 4)
    scale = 1.0 / capture.depth_unit
    for i, (depth, extrinsic) in enumerate(zip(depths, table_to_camera)):
        counts = np.rint(depth / capture.depth_unit).astype(np.uint16)
        image = o3d.t.geometry.Image(o3c.Tensor(counts))
        grid.integrate(
            keys,
            image,
            intrinsic,
            o3c.Tensor(extrinsic, o3c.float64),
            scale,
            config.depth_max,
            config.trunc_voxels,
        )
        if progress is not None:
            progress(i + 1, len(depths))
    coords, indices = grid.voxel_coordinates_and_flattened_indices()
    index = np.rint(coords.numpy() / v).astype(np.int64) - lo_index  # (M, 3) grid indices
    flat = indices.numpy().astype(np.int64)
    tsdf_all = grid.attribute("tsdf").numpy().reshape(-1)[flat]
    weight_all = grid.attribute("weight").numpy().reshape(-1)[flat]
    keep = np.all((index >= 0) & (index < dims), axis=1)
    tsdf = np.full(dims, -1.0, dtype=np.float32)
    weight = np.zeros(dims, dtype=np.float32)
    target = tuple(index[keep].T)
    tsdf[target] = tsdf_all[keep]
    weight[target] = weight_all[keep]
    return tsdf, weight, lo_index


def observation_cloud(
    capture: Capture,
    depths: list[np.ndarray],
    world_from_table: np.ndarray,
    bounds: np.ndarray,
    config: FusionConfig,
) -> np.ndarray:
    """The object's measured surface: (P, 3) float32 world points, metres.

    Every valid depth pixel of every frame (no stride) that falls inside the fused box
    ``bounds`` (2, 3), table frame, and higher above the table than ``table_clearance`` (below
    that the table's own points would "observe" the object's base), averaged per
    ``OBSERVATION_CELL`` cell.
    """
    k = capture.intrinsics
    lo = bounds[0].copy()
    lo[2] = max(lo[2], config.table_clearance)
    hi = bounds[1]
    rays = pixel_rays(k)  # (H, W, 3)
    corners = np.stack(np.meshgrid(*zip(lo, hi), indexing="ij"), axis=-1).reshape(-1, 3)
    table_to_camera = invert_rigid(capture.camera_to_world) @ world_from_table  # (N, 4, 4)
    keys, sums = [], []
    for depth, to_camera in zip(depths, table_to_camera):
        # Only pixels whose ray can meet the box: its corners' image rectangle and depth range.
        seen = corners @ to_camera[:3, :3].T + to_camera[:3, 3]  # (8, 3) camera frame
        if np.all(seen[:, 2] <= 0):
            continue
        rows, cols = slice(None), slice(None)
        if np.all(seen[:, 2] > 0):
            u, v = project(seen, k)
            cols = slice(max(int(np.floor(u.min())), 0), max(int(np.ceil(u.max())) + 1, 0))
            rows = slice(max(int(np.floor(v.min())), 0), max(int(np.ceil(v.max())) + 1, 0))
        window = depth[rows, cols]
        near, far = max(seen[:, 2].min(), 0.0), min(seen[:, 2].max(), config.depth_max)
        valid = (window > near) & (window <= far)
        z = window[valid].astype(np.float64)
        ray = rays[rows, cols][valid]  # (n, 3), unit z
        from_camera = invert_rigid(to_camera)
        # (n, 3) table frame; three broadcasts, several times faster than a BLAS (n,3)x(3,3)
        local = from_camera[:3, 3] + z[:, None] * (
            ray[:, :1] * from_camera[:3, 0] + ray[:, 1:2] * from_camera[:3, 1] + from_camera[:3, 2]
        )
        inside = np.all((local >= lo) & (local <= hi), axis=1)
        keys.append(np.floor(local[inside] / OBSERVATION_CELL).astype(np.int64))
        sums.append(local[inside])
    if not keys:
        return np.zeros((0, 3), np.float32)
    cells = np.concatenate(keys)
    local = np.concatenate(sums)
    if len(local) == 0:
        return np.zeros((0, 3), np.float32)
    cells -= cells.min(axis=0)
    flat = np.ravel_multi_index(tuple(cells.T), cells.max(axis=0) + 1)
    _, inverse, counts = np.unique(flat, return_inverse=True, return_counts=True)
    means = np.stack([np.bincount(inverse, local[:, d]) for d in range(3)], axis=1)
    means /= counts[:, None]
    world = means @ world_from_table[:3, :3].T + world_from_table[:3, 3]
    return world.astype(np.float32)


def closed_field(
    tsdf: np.ndarray, weight: np.ndarray, lo_index: np.ndarray, config: FusionConfig
) -> np.ndarray:
    """The closed signed field of step 4: (X, Y, Z) float32, negative inside, table frame."""
    v = config.voxel_size
    field = np.where(weight > 0, tsdf, -1.0).astype(np.float32)
    heights = (lo_index[2] + np.arange(field.shape[2])) * v  # (Z,) metres above the table
    first = int(np.searchsorted(heights, config.table_clearance))
    if first >= field.shape[2]:
        raise GrasptuneError("the fused volume lies entirely below the table clearance")
    field[:, :, :first] = field[:, :, first : first + 1]
    half_space = np.clip(-heights / config.trunc, -1.0, 1.0).astype(np.float32)
    return np.maximum(field, half_space[None, None, :])


#: A camera looking up from the table plane by more than this, radians, cannot be one of a
#: tabletop capture: its pose is in another convention or the wrong way round.
MAX_CAMERA_UPWARD = float(np.deg2rad(10.0))
#: Fewer distinct camera positions than this (1 cm apart), or a smaller share of the surface
#: within the observation radius of what the cameras saw, is reported: most of the mesh is
#: then the fusion's guess.
MIN_DISTINCT_VIEWS = 3
MIN_OBSERVED_SHARE = 0.3


#: The views' depths may lie at most this factor nearer or farther than the point the cameras
#: look at (a view's median depth takes in the table around the object: within about ±50 %).
DEPTH_TO_POSES_RATIO = 3.0


def _check_depth_scale(capture: Capture, depths: list[np.ndarray]) -> None:
    """Refuse a depth scale that puts the capture's median depth out of any camera's range
    (:data:`~grasptune.sensing.camera.MIN_MEDIAN_DEPTH` to ``MAX_METRES``), or, where the
    cameras look at one point (their optical axes meet near it, or the capture's target), that
    puts the views more than :data:`DEPTH_TO_POSES_RATIO` times nearer or farther than that
    point: a depth unit off by a factor of 10."""
    sample = np.concatenate([d[d > 0][:: max(1, int((d > 0).sum()) // 2000)] for d in depths])
    median = float(np.median(sample))
    hint = f"with a depth scale of {capture.depth_unit:g} m per count: is the depth scale right?"
    if not MIN_MEDIAN_DEPTH <= median <= MAX_METRES:
        raise GrasptuneError(
            f"{capture.source}: the median depth is {median:.4g} m {hint} (0.001 for "
            "millimetre depth images)"
        )
    centre = capture.target if capture.target is not None else _looked_at(capture)
    if centre is None:
        return
    eyes = capture.camera_to_world[:, :3, 3]
    expected = np.linalg.norm(eyes - centre, axis=1)
    measured = np.array([np.median(d[d > 0]) if (d > 0).any() else np.nan for d in depths])
    ratio = float(np.nanmedian(measured / expected))
    if not 1.0 / DEPTH_TO_POSES_RATIO <= ratio <= DEPTH_TO_POSES_RATIO:
        raise GrasptuneError(
            f"{capture.source}: the depth images put the scene {ratio:.2g} times as far as the "
            f"point the camera poses look at (median depth {np.nanmedian(measured):.3g} m, "
            f"poses {np.median(expected):.3g} m from it) {hint}"
        )


#: The cameras' optical axes must spread this much (radians, the root mean square of their
#: angle to the direction they pin down least) for the point they meet at to be trusted.
MIN_AXIS_SPREAD = float(np.deg2rad(10.0))


def _looked_at(capture: Capture) -> np.ndarray | None:
    """(3,) the point nearest every camera's optical axis (least squares), or None where the
    axes do not meet in front of the cameras (fewer than two views, axes spread less than
    :data:`MIN_AXIS_SPREAD`)."""
    eyes = capture.camera_to_world[:, :3, 3]
    axes = capture.camera_to_world[:, :3, 2]
    if len(eyes) < 2:
        return None
    across = np.eye(3)[None] - axes[:, :, None] * axes[:, None, :]  # (N, 3, 3) off-axis part
    matrix, vector = across.sum(axis=0), np.einsum("nij,nj->i", across, eyes)
    # The smallest eigenvalue over N is the mean squared sine between the axes and the
    # direction they pin down least: near 0 for parallel axes (a top-down sweep), whose
    # meeting point is ill-defined.
    if np.linalg.eigvalsh(matrix / len(eyes))[0] < np.sin(MIN_AXIS_SPREAD) ** 2:
        return None
    point = np.linalg.solve(matrix, vector)
    if np.any(np.einsum("ni,ni->n", point - eyes, axes) <= 0):
        return None  # behind a camera: the axes do not converge on the scene
    return point


def _towards_cameras(plane: Plane, eyes: np.ndarray) -> Plane:
    """The plane with its normal turned to the side most (M, 3) camera centres are on."""
    side = np.sign(plane.height(eyes))
    return plane if side.sum() >= 0 else Plane(plane.point, -plane.normal)


def _check_cameras_see_the_table(capture: Capture, table: Plane) -> None:
    """Refuse poses that put a camera below the table or looking up from it (a pose in the
    OpenGL convention read as OpenCV, a ROS camera_link pose, world-to-camera given for
    camera-to-world, or a wrong table plane)."""
    poses = capture.camera_to_world
    height = table.height(poses[:, :3, 3])
    upward = poses[:, :3, 2] @ table.normal  # the optical axis along the table's normal
    bad = np.flatnonzero((height <= 0) | (upward > np.sin(MAX_CAMERA_UPWARD)))
    if len(bad):
        below = int((height[bad] <= 0).sum())
        raise GrasptuneError(
            f"{capture.source}: {len(bad)} of {len(poses)} cameras (first: frame {bad[0]}) "
            f"{'lie below' if below else 'look up from'} the table plane: check the camera "
            "poses (camera-to-world, metres, of the optical frame; camera_convention opencv: "
            "x right, y down, z forward, or opengl: y up, z backward) and the table"
        )


def _check_centre_in_view(capture: Capture, centre: np.ndarray) -> None:
    """Refuse poses under which most cameras do not have the scene's centre (3,) in view, as
    world-to-camera poses given for camera-to-world (or a wrong target) do."""
    poses = capture.camera_to_world
    local = np.einsum("nji,nj->ni", poses[:, :3, :3], centre[None] - poses[:, :3, 3])
    u, v = project(local, capture.intrinsics)
    k = capture.intrinsics
    seen = (local[:, 2] > 0) & (u >= -0.5) & (u <= k.width - 0.5) & (v >= -0.5)
    seen &= v <= k.height - 0.5
    if seen.mean() < 0.5:
        what = "the target" if capture.target is not None else "the middle of the depth points"
        raise GrasptuneError(
            f"{capture.source}: {what} {np.round(centre, 3).tolist()} is in view of only "
            f"{int(seen.sum())} of {len(poses)} cameras: check the camera poses "
            "(camera-to-world, not world-to-camera; metres; of the optical frame) and the target"
        )


def _coverage_notes(capture: Capture, vertex_observation: np.ndarray) -> list[str]:
    """Notes when few distinct views were fused or little of the surface was seen."""
    notes = []
    eyes = capture.camera_to_world[:, :3, 3]
    distinct = len(np.unique(np.round(eyes / 0.01).astype(np.int64), axis=0))
    if distinct < MIN_DISTINCT_VIEWS:
        notes.append(
            f"only {distinct} distinct camera position(s): the far side of the object is the "
            "fusion's guess; capture it from around"
        )
    share = float(np.mean(vertex_observation <= OBSERVED_RADIUS))
    if share < MIN_OBSERVED_SHARE:
        notes.append(
            f"only {share:.0%} of the surface lies where a camera saw it; the rest is the "
            "fusion's guess (generate keeps grasps on observed surface only)"
        )
    return notes


#: A frame whose depth lies a median of more than this from the fused surface (metres), and
#: more than :data:`FRAME_OFF_FACTOR` times the frames' median in units of the depth noise at
#: its distance, disagrees with the others: its pose is wrong (a 3° turn or a 2 cm shift of one
#: of 12 frames at 0.25 m).
FRAME_OFF_DISTANCE = 0.0015
FRAME_OFF_FACTOR = 3.0
#: A frame with fewer pixels on the fused surface than this is not judged.
MIN_RESIDUAL_PIXELS = 200
#: At most this share of the frames is left out for disagreeing; more is only reported.
MAX_FRAMES_LEFT_OUT = 1.0 / 3.0
#: Pixels per frame compared with the fused surface (a regular subsample).
RESIDUAL_PIXELS = 20_000


def fuse(
    capture: Capture,
    config: FusionConfig | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Reconstruction:
    """Reconstruct the object of a capture (module docstring, steps 1–7): fuse, compare every
    frame's depth with the fused surface (:func:`frame_residuals`) and fuse again without the
    frames that disagree with the others (a wrong pose carves the object), with a note; where
    that second fusion fails, the first is kept."""
    config = config or FusionConfig()
    start = time.perf_counter()
    depths = [load_depth(capture, i) for i in range(len(capture))]
    valid = np.array([int((d > 0).sum()) for d in depths])
    if not valid.any():
        raise GrasptuneError(
            f"{capture.source}: no frame has any valid depth (every depth pixel is 0)"
        )
    notes: list[str] = []
    if (valid == 0).any():
        notes.append(f"{int((valid == 0).sum())} of {len(depths)} frames have no valid depth")
    _check_depth_scale(capture, depths)
    load_s = time.perf_counter() - start
    result = _fuse(capture, depths, config, progress, notes)
    start = time.perf_counter()
    residuals, distances = frame_residuals(capture, depths, result.vertices, result.faces)
    off = _disagreeing_frames(residuals, _depth_noise(capture).axial_sigma(distances))
    check_s = time.perf_counter() - start
    if off.any():
        result = _without_frames(capture, depths, config, progress, notes, result, residuals, off)
    return replace(result, timings={**result.timings, "load": load_s, "frame_check": check_s})


def _without_frames(
    capture: Capture,
    depths: list[np.ndarray],
    config: FusionConfig,
    progress: Callable[[int, int], None] | None,
    notes: list[str],
    first: Reconstruction,
    residuals: np.ndarray,
    off: np.ndarray,
) -> Reconstruction:
    """The capture fused again without the frames ``off`` (N,) bool, whose ``residuals`` (N,)
    metres disagree with the others', with a note naming them; ``first`` (the fusion of every
    frame) with that note where too many are off (over :data:`MAX_FRAMES_LEFT_OUT`, or fewer
    than 3 left) or the second fusion fails."""
    usual = float(np.nanmedian(residuals[~off]))
    which = ", ".join(f"{i} ({residuals[i] * 1000:.1f} mm)" for i in np.flatnonzero(off))
    said = (
        f"frame(s) {which} lie a median far from the surface the other frames fuse "
        f"({usual * 1000:.1f} mm): their camera poses look wrong"
    )
    keep = np.flatnonzero(~off)
    if off.sum() > MAX_FRAMES_LEFT_OUT * len(depths) or len(keep) < 3:
        return replace(first, notes=(*first.notes, f"{said}; all frames kept"))
    subset = replace(
        capture,
        depth_paths=tuple(capture.depth_paths[i] for i in keep),
        color_paths=tuple(capture.color_paths[i] for i in keep),
        camera_to_world=capture.camera_to_world[keep],
    )
    try:
        again = _fuse(subset, [depths[i] for i in keep], config, progress, notes)
    except GrasptuneError as exc:
        return replace(
            first, notes=(*first.notes, f"{said}; all frames kept (without them: {exc})")
        )
    return replace(
        again,
        notes=(*again.notes, f"{said}; fused again without them"),
        timings={k: v + first.timings.get(k, 0.0) for k, v in again.timings.items()},
        frames_left_out=tuple(int(i) for i in np.flatnonzero(off)),
    )


def _depth_noise(capture: Capture):
    """The depth-noise model of the capture's sensor (a synthetic capture records it), else
    the D435's: its σ(z) shape weighs each frame's residual by its distance."""
    from grasptune.sensing.sensor import SENSORS, get_sensor

    name = (capture.scene.get("sensor") or {}).get("name")
    return get_sensor(name if name in SENSORS else "d435")


def frame_residuals(
    capture: Capture, depths: list[np.ndarray], vertices: np.ndarray, faces: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Per frame, the median |measured − fused| depth over its pixels that see the fused
    surface, and the median fused depth there: (N,) and (N,) metres (NaN for a frame with fewer
    than :data:`MIN_RESIDUAL_PIXELS` such pixels, e.g. one whose wrong pose misses the object).

    Args:
        capture: the capture (intrinsics, poses).
        depths: its N depth images, metres (0 invalid).
        vertices: (V, 3) the fused surface, metres, the capture's world frame.
        faces: (F, 3) int triangles.
    """
    import trimesh

    from grasptune.geometry.raycast import RayCaster

    caster = RayCaster(trimesh.Trimesh(vertices, faces, process=False))
    rays = pixel_rays(capture.intrinsics)  # (H, W, 3), unit z
    step = max(1, int(np.sqrt(rays.shape[0] * rays.shape[1] / RESIDUAL_PIXELS)))
    rays = rays[::step, ::step].reshape(-1, 3)
    lengths = np.linalg.norm(rays, axis=1)
    residuals = np.full(len(depths), np.nan)
    distances = np.full(len(depths), np.nan)
    for i, (depth, pose) in enumerate(zip(depths, capture.camera_to_world)):
        measured = depth[::step, ::step].reshape(-1)
        directions = (rays / lengths[:, None]) @ pose[:3, :3].T
        distance = caster.first_hit(np.broadcast_to(pose[:3, 3], directions.shape), directions)
        seen = np.isfinite(distance) & (measured > 0)
        if seen.sum() >= MIN_RESIDUAL_PIXELS:
            fused = distance[seen] / lengths[seen]  # depth along the optical axis
            residuals[i] = float(np.median(np.abs(measured[seen] - fused)))
            distances[i] = float(np.median(fused))
    return residuals, distances


def _disagreeing_frames(residuals: np.ndarray, noise: np.ndarray) -> np.ndarray:
    """(N,) bool: frames whose residual (metres) exceeds :data:`FRAME_OFF_DISTANCE` and, in
    units of ``noise`` (N,) (the depth noise σ at each frame's distance, metres),
    :data:`FRAME_OFF_FACTOR` times the frames' median."""
    finite = np.isfinite(residuals) & np.isfinite(noise) & (noise > 0)
    if finite.sum() < 3:
        return np.zeros(len(residuals), dtype=bool)
    relative = np.zeros(len(residuals))
    relative[finite] = residuals[finite] / noise[finite]
    usual = float(np.median(relative[finite]))
    return finite & (residuals > FRAME_OFF_DISTANCE) & (relative > FRAME_OFF_FACTOR * usual)


def _fuse(
    capture: Capture,
    depths: list[np.ndarray],
    config: FusionConfig,
    progress: Callable[[int, int], None] | None,
    notes_before: list[str],
) -> Reconstruction:
    """Steps 1–6 of the module docstring on ``depths`` (metres), one per frame of ``capture``."""
    import trimesh

    from grasptune.reconstruct.contour import marching_tetrahedra

    timings: dict[str, float] = {}
    notes = list(notes_before)

    start = time.perf_counter()
    points, point_depths = _sample_points(capture, depths)
    eyes = capture.camera_to_world[:, :3, 3]
    if capture.table is not None:
        table = _towards_cameras(capture.table, eyes)
        notes.append("table plane taken from the capture")
    else:
        table = find_table(points, eyes, config)
        notes.append(f"table plane found by RANSAC: normal {np.round(table.normal, 3).tolist()}")
    _check_cameras_see_the_table(capture, table)
    centre = capture.target if capture.target is not None else np.median(points, axis=0)
    _check_centre_in_view(capture, centre)
    world_from_table = table_frame(table, centre)
    table_from_world = invert_rigid(world_from_table)
    local = points @ table_from_world[:3, :3].T + table_from_world[:3, 3]
    camera_distance = float(np.median(np.linalg.norm(eyes - world_from_table[:3, 3], axis=1)))
    radius = CROP_RADIUS_SHARE * camera_distance
    box, others = crop_object(local, point_depths, radius, config)
    notes += _crop_notes(box, others, radius)
    bounds = np.array(
        [
            [box[0, 0] - config.margin, box[0, 1] - config.margin, -2 * config.trunc],
            [box[1, 0] + config.margin, box[1, 1] + config.margin, box[1, 2] + config.margin],
        ]
    )
    timings["crop"] = time.perf_counter() - start

    start = time.perf_counter()
    tsdf, weight, lo_index = integrate_tsdf(
        capture, depths, world_from_table, bounds, config, progress
    )
    timings["integrate"] = time.perf_counter() - start

    start = time.perf_counter()
    field_values = closed_field(tsdf, weight, lo_index, config)
    vertices, faces = marching_tetrahedra(
        field_values, lo_index * config.voxel_size, config.voxel_size
    )
    if len(faces) == 0:
        raise GrasptuneError("the fused volume holds no surface: nothing was reconstructed")
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    parts = mesh.split(only_watertight=False)
    if len(parts) > 1:
        volumes = np.array([p.volume for p in parts])
        main = int(np.argmax(volumes))
        dropped = len(parts) - 1
        notes.append(
            f"kept the main body: dropped {dropped} other surface(s) (noise, inner cavities) "
            f"holding {abs(volumes).sum() - volumes[main]:.2e} m3"
        )
        mesh = parts[main]
    timings["surface"] = time.perf_counter() - start

    start = time.perf_counter()
    if config.smoothing_iterations and config.smoothing_filter == "taubin":
        trimesh.smoothing.filter_taubin(
            mesh, lamb=0.5, nu=0.53, iterations=config.smoothing_iterations
        )
    elif config.smoothing_iterations:
        trimesh.smoothing.filter_laplacian(
            mesh, lamb=0.5, iterations=config.smoothing_iterations, volume_constraint=True
        )
    vertices, faces = trimesh.remesh.subdivide_to_size(
        mesh.vertices, mesh.faces, max_edge=config.max_edge, max_iter=20
    )
    vertices = vertices @ world_from_table[:3, :3].T + world_from_table[:3, 3]
    timings["remesh"] = time.perf_counter() - start

    start = time.perf_counter()
    observations = observation_cloud(capture, depths, world_from_table, bounds, config)
    normals = observation_normals(observations)
    vertex_observation = ObservedSurface(observations, normals).distance(vertices)
    timings["observation"] = time.perf_counter() - start
    notes += _coverage_notes(capture, vertex_observation)
    return Reconstruction(
        np.asarray(vertices, dtype=np.float64),
        np.asarray(faces, dtype=np.int64),
        table,
        world_from_table,
        bounds,
        len(depths),
        tuple(notes),
        timings,
        observations,
        normals,
        vertex_observation.astype(np.float32),
    )
