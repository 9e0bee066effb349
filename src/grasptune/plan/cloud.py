"""Scene clouds: a depth view (or a point cloud) turned into the object points a hand search uses.

Frames. Every cloud here is in a *table frame*: metres, z up along the table's normal, the table
top the plane z = ``table_z``; the camera frame is OpenCV (x right, y down, z forward,
:mod:`grasptune.sensing.camera`). A simulated view's table frame is the simulator's world; a real
view's is made from the table plane (given, or found by RANSAC, :func:`find_table`) by
:class:`grasptune.plan.planner.GraspPlanner`, which moves the grasps back to the camera frame.

Steps and parameters (each with its source):

1. :func:`cloud_from_depth` — the valid pixels are back-projected; the table is removed by
   height (see :func:`table_margin`), optionally everything outside a workspace box (the
   evaluation uses ``crop_half`` = 0.2 m around the object) is dropped, and so are isolated
   points (fewer than 10 others within 5 mm: the few table pixels whose noise lifted them over
   the cut). :func:`capture_cloud` renders a simulated view
   (:class:`grasptune.sensing.render.Renderer` with the D435-like noise model of
   :mod:`grasptune.sensing.sensor` at 640 × 480) and does the same.
2. :func:`preprocess_cloud` — voxel downsampling at 3 mm (GPG's ``voxelize`` 0.003 m, also the
   offline datasets' surface spacing :data:`~grasptune.defaults.SPACING`, so closing regions
   online and offline have the same density) and normals by Open3D ``estimate_normals`` (PCA of
   the neighbours within 1 cm, at most 30) oriented towards the camera. GPG uses a 3 cm radius
   for its normals on whole table scenes; on a 6 cm box that would tilt every normal within 3 cm
   of an edge, i.e. the whole face, so we take 1 cm: ~35 points of a 3 mm cloud, which averages
   2 mm depth noise down to a few degrees.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from grasptune.errors import GrasptuneError
from grasptune.geometry.plane import Plane
from grasptune.sensing.camera import D435_COLOUR_640, Intrinsics, pixel_rays
from grasptune.sensing.sensor import DEPTH_UNIT, SensorModel, get_sensor

if TYPE_CHECKING:
    from grasptune.sensing.render import Renderer, TableScene

#: Half side of the workspace box kept around the target, metres.
CROP_HALF = 0.2

#: Table removal: points less than TABLE_SIGMAS vertical noise σ plus TABLE_EXTRA metres above the
#: table are dropped (see :func:`table_margin`).
TABLE_SIGMAS = 3.0
TABLE_EXTRA = 0.0015

#: Voxel size of the preprocessed cloud, metres (GPG: 3 mm).
VOXEL = 0.003

#: Neighbourhood radius of the normals, metres (GPG uses 3 cm on table scenes; see module doc).
NORMAL_RADIUS = 0.01

#: Isolated-point removal of the raw cloud: keep points with at least this many others within
#: the radius (metres). A surface seen by the D435 at 0.7 m holds ~1 pixel per 1.1 mm square, so
#: even an edge keeps ~15 neighbours within 5 mm; a table pixel that passed the height cut
#: (a 3σ tail: 0.1 % of the table) has ~0.3.
OUTLIER_NEIGHBOURS = 10
OUTLIER_RADIUS = 0.005
#: The radius grows with the cloud's point spacing, to this many spacings (a pixel's footprint
#: z / f of a depth image at the cloud's median depth, else the median distance to the nearest
#: point), so that a coarser image keeps the same neighbours per surface patch: at 320 x 240 a
#: fixed 5 mm would drop most of an object's steep faces. At the D435's 640 x 480 colour camera
#: the 5 mm floor decides up to a median depth of 0.85 m (3.6 x 0.85 / 615 = 5 mm), beyond the
#: simulated views' 0.45-0.7 m (training) and 0.4-0.8 m (perturbed evaluation), so those views
#: are unchanged.
OUTLIER_SPACINGS = 3.6


@dataclass(frozen=True)
class SceneCloud:
    """The point cloud of one view, table frame (module docstring).

    Attributes:
        points: (N, 3) float64, metres, table frame.
        normals: (N, 3) float64 unit normals oriented towards the camera, or None before
            :func:`preprocess_cloud`.
        camera: (3,) float64, the camera centre, metres, table frame.
        target: (3,) float64, the centre of the workspace box the cloud was cropped to, or of
            the cloud's bounding box when it was not cropped.
        table_z: height of the table plane, metres; −inf when there is no table.
        voxel: voxel size the cloud was downsampled at, metres (0: raw back-projected pixels).
        depth: (H, W) float64 measured depth image, metres, 0 where invalid (None when the
            cloud did not come from a depth image).
        intrinsics: the camera of ``depth``.
        camera_to_world: (4, 4) its pose, OpenCV frame.
    """

    points: np.ndarray
    normals: np.ndarray | None
    camera: np.ndarray
    target: np.ndarray
    table_z: float = 0.0
    voxel: float = 0.0
    depth: np.ndarray | None = None
    intrinsics: Intrinsics | None = None
    camera_to_world: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.points)


def table_margin(sensor: SensorModel, depth: np.ndarray, vertical: np.ndarray) -> np.ndarray:
    """Height above the table below which a measured point is taken to be the table, metres.

    margin = 3 σ(z) |r_z| + 1.5 mm, with σ(z) the sensor's axial noise at the pixel's depth z,
    r the pixel's ray (unit optical-axis component) in the world, so σ(z) |r_z| is the noise's
    vertical component; 1.5 mm covers the 1 mm quantisation (±0.5 mm) and the lateral jitter
    (a pixel taking a neighbour's depth moves a table point by about 1 mm vertically at 0.7 m and
    35° elevation). For the D435 this is 4–7 mm over 0.45–0.7 m. Object points that low are
    dropped too: no finger can reach below the table clearance anyway.

    Args:
        sensor: the noise model.
        depth: (N,) measured depth along the optical axis, metres.
        vertical: (N,) |r_z| of each pixel's ray.
    """
    return TABLE_SIGMAS * sensor.axial_sigma(depth) * vertical + TABLE_EXTRA


def cloud_from_points(
    points: np.ndarray,
    camera_to_world: np.ndarray,
    sensor: SensorModel | str = "d435",
    *,
    normals: np.ndarray | None = None,
    table_z: float = 0.0,
    target: np.ndarray | None = None,
    crop_half: float | None = CROP_HALF,
    crop_box: np.ndarray | None = None,
    crop_to_world: np.ndarray | None = None,
    depth_image: np.ndarray | None = None,
    intrinsics: Intrinsics | None = None,
) -> SceneCloud:
    """The object points of one view, table frame (the table itself removed).

    Args:
        points: (N, 3) float, metres, camera frame (OpenCV), all with z > 0.
        camera_to_world: (4, 4) camera pose in the table frame, OpenCV camera frame, metres.
        sensor: the depth noise model (or a preset name) whose σ sets the table margin.
        normals: (N, 3) unit normals of the points, camera frame, or None.
        table_z: the table height in the table frame, metres; −inf: no table to remove.
        target: (3,) centre of a workspace box of half side ``crop_half``, table frame: points
            with |x − tx| or |y − ty| above it, or higher than tz + crop_half, are dropped.
            None: no such box.
        crop_half: half side of that box, metres (None: no box even with a target).
        crop_box: (2, 3) min and max corners of a box, metres, in the frame ``crop_to_world``
            places in the table frame (default the table frame); points outside are dropped.
        crop_to_world: (4, 4) pose of the crop box's frame in the table frame.
        depth_image: (H, W) float metres, 0 where invalid: the depth image the points came
            from (kept for the hidden-finger test), with its ``intrinsics``.
        intrinsics: the camera of ``depth_image``.

    Returns:
        A :class:`SceneCloud` of the kept points (``voxel`` 0; ``normals`` the kept ones in the
        table frame, or None).

    Raises:
        GrasptuneError: when no object point remains.
    """
    if isinstance(sensor, str):
        sensor = get_sensor(sensor)
    camera_to_world = np.asarray(camera_to_world, dtype=float)
    camera_points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    rotation, eye = camera_to_world[:3, :3], camera_to_world[:3, 3]
    world = camera_points @ rotation.T + eye  # (N, 3) table frame
    keep = np.ones(len(world), dtype=bool)
    if np.isfinite(table_z):
        along_axis = camera_points[:, 2]  # depth along the optical axis, metres
        with np.errstate(divide="ignore", invalid="ignore"):
            vertical = np.abs(world[:, 2] - eye[2]) / along_axis  # |r_z| of the unit-z ray
        keep &= world[:, 2] - table_z > table_margin(sensor, along_axis, vertical)
    if target is not None and crop_half is not None:
        target = np.asarray(target, dtype=float).reshape(3)
        keep &= np.all(np.abs(world[:, :2] - target[:2]) <= crop_half, axis=1)
        keep &= world[:, 2] <= target[2] + crop_half
    if crop_box is not None:
        box = np.asarray(crop_box, dtype=float).reshape(2, 3)
        local = world
        if crop_to_world is not None:
            frame = np.asarray(crop_to_world, dtype=float)
            local = (world - frame[:3, 3]) @ frame[:3, :3]
        below_or_above = np.all((local[:, :2] >= box[0, :2]) & (local[:, :2] <= box[1, :2]), 1)
        in_box = below_or_above & (local[:, 2] >= box[0, 2]) & (local[:, 2] <= box[1, 2])
        if not in_box.any():
            if below_or_above.any():  # the box is where the scene is, and holds nothing
                raise EmptySceneError(
                    "no measured point lies inside the crop box "
                    f"({int(below_or_above.sum())} lie below or above it)"
                )
            raise GrasptuneError(
                f"no measured point lies inside the crop box or below or above it "
                f"({len(camera_points)} in all): is it in the camera pose's base frame (a "
                "capture's world frame; the camera frame without a camera pose), in metres?"
            )
        keep &= in_box
    index = np.flatnonzero(keep)
    if len(index):
        spacing = point_spacing(world[index], camera_points[index, 2], intrinsics)
        radius = max(OUTLIER_RADIUS, OUTLIER_SPACINGS * spacing)
        index = index[_isolated_kept(world[index], radius)]
    if len(index) == 0:
        where = (
            f" within {crop_half:g} m of the target {np.round(target, 3).tolist()}"
            if target is not None and crop_half is not None
            else ""
        )
        if crop_box is not None:
            where += " inside the crop box"
        raise EmptySceneError(
            f"the camera sees no object point{where} above the table "
            f"({len(camera_points)} measured points in all)"
        )
    world = world[index]
    if target is None:
        target = (world.min(axis=0) + world.max(axis=0)) / 2
    kept_normals = None
    if normals is not None:
        kept_normals = np.asarray(normals, dtype=np.float64).reshape(-1, 3)[index] @ rotation.T
    return SceneCloud(
        world,
        kept_normals,
        eye.copy(),
        np.asarray(target, dtype=float),
        float(table_z),
        0.0,
        depth_image,
        intrinsics,
        camera_to_world.copy(),
    )


def cloud_from_depth(
    depth: np.ndarray,
    intrinsics: Intrinsics,
    camera_to_world: np.ndarray,
    sensor: SensorModel | str = "d435",
    *,
    mask: np.ndarray | None = None,
    **crop,
) -> SceneCloud:
    """The object points of one depth image, table frame: :func:`cloud_from_points` of its
    back-projected valid pixels.

    Args:
        depth: (H, W) float depth along the optical axis, metres, 0 where invalid.
        intrinsics: the depth image's camera (its width × height must be W × H).
        camera_to_world: (4, 4) camera pose in the table frame, OpenCV camera frame, metres.
        sensor: the depth noise model (or a preset name) whose σ sets the table margin.
        mask: (H, W) bool, pixels that may be used (e.g. an object mask).
        **crop: ``table_z``, ``target``, ``crop_half``, ``crop_box``, ``crop_to_world`` of
            :func:`cloud_from_points`.
    """
    depth = np.asarray(depth, dtype=np.float64)
    if depth.shape != (intrinsics.height, intrinsics.width):
        raise GrasptuneError(
            f"the depth image is {depth.shape[1]} x {depth.shape[0]} pixels but the camera is "
            f"{intrinsics.width} x {intrinsics.height}"
        )
    valid = depth > 0
    if mask is not None:
        valid &= np.asarray(mask, dtype=bool)
    points = depth[valid][:, None] * pixel_rays(intrinsics)[valid]  # (N, 3) camera frame
    image = np.where(depth > 0, depth, 0.0)
    return cloud_from_points(
        points, camera_to_world, sensor, depth_image=image, intrinsics=intrinsics, **crop
    )


def capture_cloud(
    scene: TableScene,
    camera_to_world: np.ndarray,
    rng: np.random.Generator,
    sensor: SensorModel | str = "d435",
    intrinsics: Intrinsics = D435_COLOUR_640,
    target: np.ndarray | None = None,
    crop_half: float = CROP_HALF,
    renderer: Renderer | None = None,
) -> SceneCloud:
    """Render one noisy depth view of a simulated scene and return its object points.

    Args:
        scene: the posed object on the table (:func:`grasptune.sensing.views.table_scene`);
            the table plane must be horizontal (normal +z).
        camera_to_world: (4, 4) camera pose, OpenCV frame, metres, world (= table) frame.
        rng: randomness of the sensor noise.
        sensor: a :class:`SensorModel` or a preset name (``"d435"``, ``"d415"``, ``"ideal"``).
        intrinsics: the depth-aligned camera (D435 colour stream at 640 × 480 by default).
        target: (3,) centre of the workspace box; default the centre of the object's bounding box.
        crop_half: half side of the workspace box, metres (:func:`cloud_from_depth`).
        renderer: a :class:`~grasptune.sensing.render.Renderer` of this ``scene`` to reuse.

    Returns:
        A :class:`SceneCloud` of the raw back-projected points (``normals`` None, ``voxel`` 0).

    Raises:
        GrasptuneError: when no object point remains (the camera looks away, or everything
            is out of range).
    """
    from grasptune.sensing.render import Renderer

    if isinstance(sensor, str):
        sensor = get_sensor(sensor)
    table: Plane = scene.table
    if not np.allclose(table.normal, [0.0, 0.0, 1.0], atol=1e-9):
        raise GrasptuneError(f"the table must be horizontal (normal +z), got {table.normal}")
    if target is None:
        target = (scene.vertices.min(axis=0) + scene.vertices.max(axis=0)) / 2
    renderer = Renderer(scene) if renderer is None else renderer
    view = renderer.render(intrinsics, np.asarray(camera_to_world, dtype=float), sensor, rng)
    return cloud_from_depth(
        view.depth.astype(np.float64) * DEPTH_UNIT,
        intrinsics,
        camera_to_world,
        sensor,
        table_z=float(table.point[2]),
        target=target,
        crop_half=crop_half,
    )


#: RANSAC of the table plane: inlier distance (metres), iterations, and the largest angle
#: (radians) between the plane's normal and the expected "up" when one is known. 5 mm is about
#: 3σ of the D435's noise at 0.7 m plus the 1 mm quantisation.
TABLE_RANSAC_DISTANCE = 0.005
TABLE_RANSAC_ITERATIONS = 1000
TABLE_MAX_TILT = float(np.deg2rad(30.0))


class EmptySceneError(GrasptuneError):
    """No object point is left in a view (an empty table, or a crop that holds nothing)."""


class TableTiltError(GrasptuneError):
    """The largest plane of a view is too far from the expected "up" to be the table."""

    def __init__(self, message: str, tilt: float) -> None:
        super().__init__(message)
        self.tilt = tilt
        """The plane's angle from "up", radians."""


def find_table(
    points: np.ndarray,
    viewpoint: np.ndarray,
    seed: int = 0,
    up: np.ndarray | None = None,
    distance: float = TABLE_RANSAC_DISTANCE,
) -> Plane:
    """The dominant plane of a view (RANSAC, Open3D ``segment_plane``), normal towards the camera.

    Args:
        points: (N, 3) float, metres, any frame.
        viewpoint: (3,) the camera centre in that frame; the normal points to its side.
        seed: Open3D's RANSAC seed (the result is deterministic for a seed).
        up: (3,) the expected table normal in that frame (e.g. the base's +z); a plane tilted
            more than :data:`TABLE_MAX_TILT` from it is refused.
        distance: inlier distance, metres.

    Raises:
        GrasptuneError: with too few points, or when no plane is found.
        TableTiltError: when the plane found is tilted too far from ``up``.
    """
    import open3d as o3d

    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(points) < 100:
        raise GrasptuneError(
            f"{len(points)} points are too few to find the table plane; give it (--table)"
        )
    o3d.utility.random.seed(int(seed))
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    model, inliers = pcd.segment_plane(distance, 3, TABLE_RANSAC_ITERATIONS)
    normal = np.asarray(model[:3], dtype=float)
    length = float(np.linalg.norm(normal))
    if not np.isfinite(length) or length < 1e-9 or len(inliers) < 0.05 * len(points):
        raise GrasptuneError("no table plane found in the view; give it (--table)")
    normal /= length
    point = points[np.asarray(inliers)].mean(axis=0)
    if np.dot(np.asarray(viewpoint, dtype=float) - point, normal) < 0:
        normal = -normal
    if up is not None:
        tilt = Plane(point, normal).tilt(up)
        if tilt > TABLE_MAX_TILT:
            raise TableTiltError(
                f"the largest plane in the view is tilted {np.rad2deg(tilt):.0f}° from the "
                "base's +z, so it is not the table; give the table plane (--table)",
                tilt,
            )
    return Plane(point, normal)


def table_frame(table: Plane) -> np.ndarray:
    """(4, 4) table-to-frame pose of a plane's table frame: origin on the plane at ``point``,
    z along the normal; x is the frame's x (or y) projected onto the plane."""
    z = np.asarray(table.normal, dtype=float)
    z = z / np.linalg.norm(z)
    seed_axis = np.eye(3)[0] if abs(z[0]) < 0.9 else np.eye(3)[1]
    x = seed_axis - np.dot(seed_axis, z) * z
    x /= np.linalg.norm(x)
    pose = np.eye(4)
    pose[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
    pose[:3, 3] = table.point
    return pose


#: Points whose nearest-neighbour distance estimates a cloud's spacing (a random subset).
SPACING_SAMPLES = 2000


def point_spacing(
    points: np.ndarray, depth: np.ndarray, intrinsics: Intrinsics | None = None
) -> float:
    """A cloud's typical distance between neighbouring points, metres.

    Args:
        points: (N, 3) float, metres, N ≥ 1.
        depth: (N,) their depth along the optical axis, metres.
        intrinsics: the depth image's camera the points came from, or None (a bare cloud).

    Returns:
        With ``intrinsics``: a pixel's footprint at the median depth, median z / min(fx, fy).
        Without: the median distance from up to :data:`SPACING_SAMPLES` points (evenly spread
        over the array) to their nearest other point; 0 for a single point.
    """
    if intrinsics is not None:
        return float(np.median(depth)) / min(intrinsics.fx, intrinsics.fy)
    if len(points) < 2:
        return 0.0
    from scipy.spatial import cKDTree

    probe = np.linspace(0, len(points) - 1, min(len(points), SPACING_SAMPLES)).astype(np.int64)
    distances, _ = cKDTree(points).query(points[probe], k=2)
    return float(np.median(distances[:, 1]))


def _isolated_kept(points: np.ndarray, radius: float = OUTLIER_RADIUS) -> np.ndarray:
    """Sorted indices of the (N, 3) points with at least OUTLIER_NEIGHBOURS others within
    ``radius`` metres."""
    import open3d as o3d

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    _, kept = pcd.remove_radius_outlier(nb_points=OUTLIER_NEIGHBOURS + 1, radius=radius)
    return np.sort(np.asarray(kept, dtype=np.int64))


def preprocess_cloud(
    cloud: SceneCloud, voxel: float = VOXEL, normal_radius: float = NORMAL_RADIUS
) -> SceneCloud:
    """Voxel-downsample and estimate normals oriented towards the camera.

    Args:
        cloud: a raw cloud (:func:`cloud_from_depth`); when it already has normals they are
            averaged per voxel instead of estimated.
        voxel: voxel size, metres (each occupied voxel becomes the mean of its points).
        normal_radius: neighbourhood radius of the normals, metres (at most 30 neighbours).

    Returns:
        A new :class:`SceneCloud` with ``normals`` set and ``voxel`` recorded.
    """
    import open3d as o3d

    if len(cloud.points) == 0:
        raise GrasptuneError("the scene cloud is empty: nothing to preprocess")
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(cloud.points))
    if cloud.normals is not None:
        pcd.normals = o3d.utility.Vector3dVector(np.asarray(cloud.normals, dtype=np.float64))
    pcd = pcd.voxel_down_sample(voxel)
    if cloud.normals is None:
        radius = o3d.geometry.KDTreeSearchParamHybrid(radius=normal_radius, max_nn=30)
        pcd.estimate_normals(radius)
    else:
        pcd.normalize_normals()
    pcd.orient_normals_towards_camera_location(cloud.camera)
    points = np.asarray(pcd.points, dtype=np.float64)
    normals = np.asarray(pcd.normals, dtype=np.float64)
    return replace(cloud, points=points, normals=normals, voxel=float(voxel))
