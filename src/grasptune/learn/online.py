"""Online grasp candidates: a virtual depth camera sees the object on a table, GPG samples hands.

This is the perception half of the closed-loop evaluation (issue 4): the object stands posed on a
table, a head/wrist RGB-D camera takes one view, and grasp candidates are sampled from the scene
point cloud as GPG (atenpas/gpg, used by PointNetGPD's online demo) does. A network then scores
their closing regions; the MuJoCo execution is elsewhere.

World frame: metres, z up, the table top is the plane z = ``table_z`` (0 by default) and the
object is already posed in the world resting on it. Camera frame: OpenCV (x right, y down, z
forward), as in :mod:`grasptune.reconstruct.camera`. Grasp frame (``DESIGN.md``): origin at the
centre of the closing region, x the approach (palm → object), y the closing axis, z = x × y.

Pipeline and parameters (each with its source):

1. :func:`view_camera` — a look-at pose at 0.45–0.7 m from the target, 35–65° above the table,
   random azimuth: the range of a robot's head camera or a wrist camera held over the table, all
   beyond the D435's minimum range (0.18 m) and where its noise is 1–2 mm.
2. :func:`capture_cloud` — :class:`~grasptune.reconstruct.render.Renderer` with the D435-like
   noise model (:mod:`grasptune.reconstruct.sensor`: σ(z) = 0.2 mm + 3.58e-3 z², lateral jitter,
   stereo shadows, invalid grazing and edge pixels, 1 mm quantisation) at 640 × 480
   (:data:`~grasptune.reconstruct.camera.D435_COLOUR_640`). The valid pixels are back-projected;
   the table is removed by height (see :func:`table_margin`), everything outside a workspace
   box around the target (``crop_half`` = 0.2 m) is dropped, and so are isolated points (fewer
   than 10 others within 5 mm: the few table pixels whose noise lifted them over the cut).
3. :func:`preprocess_cloud` — voxel downsampling at 3 mm (GPG's ``voxelize`` 0.003 m, also the
   offline datasets' surface spacing :data:`~grasptune.defaults.SPACING`, so closing
   regions online and offline have the same density) and normals by
   Open3D ``estimate_normals`` (PCA of the neighbours within 1 cm, at most 30) oriented towards
   the camera. GPG uses a 3 cm radius for its normals on whole table scenes; on a 6 cm box that
   would tilt every normal within 3 cm of an edge, i.e. the whole face, so we take 1 cm: ~35
   points of a 3 mm cloud, which averages 2 mm depth noise down to a few degrees.
4. :func:`sample_candidates` — GPG's hand search, whole-array numpy over all hands:

   * ``num_samples`` cloud points drawn uniformly (GPG ``num_samples``; 100 here, which gives
     500–800 distinct hands on a 10 cm object: each candidate costs a network pass later);
   * local frame from M = Σ nnᵀ over the normals within ``frame_radius`` = 1 cm (GPG's
     ``nn_radius`` 0.01): normal axis = eigenvector of the largest eigenvalue (oriented towards
     the camera), curvature axis = smallest, binormal = normal × curvature axis;
   * ``num_angles`` = 8 hand orientations about the curvature axis over [−π/2, π/2] (GPG
     ``num_orientations`` 8): approach x = −normal turned by the angle about the curvature axis,
     z = curvature axis, y = z × x (⊥ both; right-handed, z = x × y);
   * ``num_offsets`` = 7 finger placements along y (12 mm apart for the Franka; with 5, 18 mm
     apart, a centred hand on a 75 mm brick was missing and only hands against one side were
     left), the sample point anywhere from 5 mm inside one
     finger to 5 mm inside the other (GPG's finger placements across the hand);
   * each hand starts backed off (the sample point ``start_clearance`` = 5 mm beyond the
     fingertips) and is pushed along x in ``depth_step`` = 5 mm steps (GPG's deepening step) until
     the palm face reaches the sample point. A step is valid when no cloud point lies inside the
     palm or a finger (:func:`grasptune.geometry.collision.collides`) and no corner of those boxes
     is below ``table_z + table_clearance`` (2 mm). The hand travels through every step from the
     start, so only the unbroken run of valid steps counts; of those, the deepest that has the
     sample point at least ``min_bite`` = 5 mm behind the fingertips (GPG's ``init_bite``, 1 cm
     on its 6 cm fingers; here scaled to the 17.8 mm pad) and whose closing region holds at least
     ``min_points`` cloud points is kept. The path before the start pose is not checked (nor
     is it in GPG): the hand comes from the camera's side, where the cloud is;
   * duplicates (origins within 5 mm and rotations within 15° modulo the flip about the
     approach, :func:`grasptune.geometry.dedup.deduplicate`) are removed, the more symmetric
     closing kept;
   * the closing regions (:func:`grasptune.geometry.closing_region.closing_regions`) are
     resampled to P = 750 points, as the dataset stores them.

   ``min_points``: PointNetGPD drops closing regions with fewer than 50 points, in a box of
   w/2 × w/2 = 42.5 × 42.5 mm cross-section (its ``model/dataset.py``). Our region's
   cross-section is the pad (L × H, 17.8 × 18 mm for the Franka), about 5.6× smaller, and a flat
   surface crossing it in a 3 mm cloud holds L·H / s² ≈ 36 points. The default asks for half of
   such a patch, ceil(0.5 · L·H / s²) (18 for the Franka): one visible face between the pads is
   enough, since a single view sees only the side of the object towards the camera.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np

from grasptune.defaults import REGION_POINTS
from grasptune.errors import GrasptuneError
from grasptune.geometry.closing_region import closing_regions
from grasptune.geometry.collision import collides
from grasptune.geometry.dedup import deduplicate
from grasptune.geometry.point_grid import build_grid
from grasptune.geometry.rotations import points_in_frames, poses_from
from grasptune.gripper import GripperSpec
from grasptune.learn.views import MAX_APPROACH_VIEW_ANGLE
from grasptune.reconstruct.camera import D435_COLOUR_640, Intrinsics, pixel_rays, project
from grasptune.reconstruct.capture import Plane
from grasptune.reconstruct.plan import look_at
from grasptune.reconstruct.render import Renderer, TableScene
from grasptune.reconstruct.sensor import DEPTH_UNIT, SensorModel, get_sensor
from grasptune.sim.tabletop import APPROACH_DISTANCE

#: Camera distance to the target, metres: a head camera over a table or a wrist camera above it.
VIEW_DISTANCE = (0.45, 0.7)

#: Camera elevation above the table plane, degrees.
VIEW_ELEVATION_DEG = (35.0, 65.0)

#: Half side of the workspace box kept around the target, metres.
CROP_HALF = 0.2

#: Table removal: points less than TABLE_SIGMAS vertical noise σ plus TABLE_EXTRA metres above the
#: table are dropped (see :func:`table_margin`).
TABLE_SIGMAS = 3.0
TABLE_EXTRA = 0.0015

#: A posed object may dip this far below the table (mesh noise), metres; more is refused.
TABLE_PENETRATION_TOLERANCE = 0.002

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

#: Radius of the Σ nnᵀ neighbourhood of the local frames, metres (GPG ``nn_radius``).
FRAME_RADIUS = 0.01

#: Duplicate tolerance of the candidates: origin distance (metres) and rotation angle (radians).
DEDUP_DISTANCE = 0.005
DEDUP_ANGLE = float(np.deg2rad(15.0))


@dataclass(frozen=True)
class SceneCloud:
    """The point cloud of one view, world frame.

    Attributes:
        points: (N, 3) float64, metres, world frame.
        normals: (N, 3) float64 unit normals oriented towards the camera, or None before
            :func:`preprocess_cloud`.
        camera: (3,) float64, the camera centre, metres, world frame.
        target: (3,) float64, the centre of the workspace box the cloud was cropped to.
        table_z: height of the table plane, metres.
        voxel: voxel size the cloud was downsampled at, metres (0: raw back-projected pixels).
        depth: (H, W) float64 measured depth image, metres, 0 where invalid (None when the
            cloud did not come from :func:`capture_cloud`).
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


class Candidates(NamedTuple):
    """Grasp candidates sampled from a scene cloud (M of them).

    Attributes:
        poses: (M, 4, 4) float64, the grasp frame in the world, metres.
        points: (M, P, 3) float32, closing-region points in the grasp frame, metres, resampled
            to P (with replacement when fewer).
        counts: (M,) int64, cloud points in each closing region before resampling.
        sample_index: (M,) int64, the index in the cloud of the sampled point the hand came from.
        angles: (M,) float64, the hand's rotation about the curvature axis, radians.
        offsets: (M,) float64, the grasp origin's offset along y from the sample point, metres.
        depths: (M,) float64, the origin's offset along x from the sample point, metres (the
            sample point is at x = −depth in the grasp frame).
        asymmetry_weight: (M,) float64 in [0, 1], ``DESIGN.md``'s closing symmetry weight.
        width: the gripper's opening used (its max opening), metres.
        centroids: (M, 3) float32, the mean of the cloud's points in each grasp's frame, metres
            (the network's second input, ``ModelConfig.centroid_input``).
    """

    poses: np.ndarray
    points: np.ndarray
    counts: np.ndarray
    sample_index: np.ndarray
    angles: np.ndarray
    offsets: np.ndarray
    depths: np.ndarray
    asymmetry_weight: np.ndarray
    width: float
    centroids: np.ndarray

    def __len__(self) -> int:
        return len(self.poses)


def table_scene(
    vertices: np.ndarray, faces: np.ndarray, object_to_world: np.ndarray | None = None
) -> TableScene:
    """A :class:`TableScene` for an object posed in the world on the table z = 0.

    Args:
        vertices: (V, 3) float, metres, the object's own frame.
        faces: (F, 3) int triangles.
        object_to_world: (4, 4) the object's pose (e.g. a stable pose resting on z = 0);
            identity when the vertices are already in the world.

    Raises:
        GrasptuneError: when the posed object dips more than 2 mm below the table.
    """
    pose = np.eye(4) if object_to_world is None else np.asarray(object_to_world, dtype=float)
    vertices = np.asarray(vertices, dtype=float) @ pose[:3, :3].T + pose[:3, 3]
    lowest = float(vertices[:, 2].min())
    if lowest < -TABLE_PENETRATION_TOLERANCE:
        raise GrasptuneError(
            f"the posed object reaches {lowest * 1000:.1f} mm below the table (z = 0); "
            "pose it resting on the table (lowest point at z = 0)"
        )
    table = Plane(np.zeros(3), np.array([0.0, 0.0, 1.0]))
    return TableScene(vertices, np.asarray(faces, dtype=np.int64), pose, table)


def view_camera(
    target: np.ndarray,
    rng: np.random.Generator,
    distance: tuple[float, float] = VIEW_DISTANCE,
    elevation_deg: tuple[float, float] = VIEW_ELEVATION_DEG,
) -> np.ndarray:
    """A random camera pose looking at ``target`` from above the table.

    Distance and elevation are uniform in their ranges, the azimuth uniform in [0, 2π); the
    image's "up" is towards +z (:func:`grasptune.reconstruct.plan.look_at`).

    Args:
        target: (3,) the point on the optical axis, metres, world frame.
        rng: draws distance, elevation and azimuth.
        distance: (min, max) camera-to-target distance, metres.
        elevation_deg: (min, max) elevation above the table plane, degrees, in [0, 90).

    Returns:
        (4, 4) float64 ``camera_to_world``, OpenCV camera frame.
    """
    lo, hi = elevation_deg
    if not (0.0 <= lo <= hi < 90.0):
        raise GrasptuneError(f"camera elevation must be in [0, 90) degrees, got {lo:g}, {hi:g}")
    if not (0.0 < distance[0] <= distance[1]):
        raise GrasptuneError(f"camera distance must be positive, got {distance}")
    d = rng.uniform(*distance)
    elevation = np.deg2rad(rng.uniform(lo, hi))
    azimuth = rng.uniform(0.0, 2.0 * np.pi)
    direction = np.array(
        [
            np.cos(elevation) * np.cos(azimuth),
            np.cos(elevation) * np.sin(azimuth),
            np.sin(elevation),
        ]
    )
    target = np.asarray(target, dtype=float).reshape(3)
    return look_at(target + d * direction, target)[0]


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
    """Render one noisy depth view of the scene and return its object points (no table).

    Args:
        scene: the posed object on the table (:func:`table_scene`); the table plane must be
            horizontal (normal +z).
        camera_to_world: (4, 4) camera pose, OpenCV frame, metres, world frame.
        rng: randomness of the sensor noise.
        sensor: a :class:`SensorModel` or a preset name (``"d435"``, ``"d415"``, ``"ideal"``).
        intrinsics: the depth-aligned camera (D435 colour stream at 640 × 480 by default).
        target: (3,) centre of the workspace box; default the centre of the object's bounding box.
        crop_half: half side of the workspace box, metres: points with |x − tx| or |y − ty| above
            it, or higher than tz + crop_half, are dropped.
        renderer: a :class:`Renderer` of this ``scene`` to reuse over several views.

    Returns:
        A :class:`SceneCloud` of the raw back-projected points (``normals`` None, ``voxel`` 0).

    Raises:
        GrasptuneError: when no object point remains (the camera looks away, or everything
            is out of range).
    """
    if isinstance(sensor, str):
        sensor = get_sensor(sensor)
    table = scene.table
    if not np.allclose(table.normal, [0.0, 0.0, 1.0], atol=1e-9):
        raise GrasptuneError(f"the table must be horizontal (normal +z), got {table.normal}")
    table_z = float(table.point[2])
    if target is None:
        target = (scene.vertices.min(axis=0) + scene.vertices.max(axis=0)) / 2
    target = np.asarray(target, dtype=float).reshape(3)
    camera_to_world = np.asarray(camera_to_world, dtype=float)
    renderer = Renderer(scene) if renderer is None else renderer
    view = renderer.render(intrinsics, camera_to_world, sensor, rng)
    valid = view.depth > 0
    depth = view.depth[valid].astype(np.float64) * DEPTH_UNIT  # (N,) metres
    rays = pixel_rays(intrinsics)[valid] @ camera_to_world[:3, :3].T  # (N, 3) world
    points = camera_to_world[:3, 3] + depth[:, None] * rays
    keep = points[:, 2] - table_z > table_margin(sensor, depth, np.abs(rays[:, 2]))
    keep &= np.all(np.abs(points[:, :2] - target[:2]) <= crop_half, axis=1)
    keep &= points[:, 2] <= target[2] + crop_half
    points = points[keep]
    if len(points):
        points = _drop_isolated(points)
    if len(points) == 0:
        raise GrasptuneError(
            f"the camera sees no object point within {crop_half:g} m of the target "
            f"{np.round(target, 3).tolist()} ({int(valid.sum())} valid depth pixels in all); "
            "point the camera at the object (see view_camera)"
        )
    return SceneCloud(
        points,
        None,
        camera_to_world[:3, 3].copy(),
        target,
        table_z,
        0.0,
        view.depth.astype(np.float64) * DEPTH_UNIT,
        intrinsics,
        camera_to_world.copy(),
    )


OCCLUSION_MARGIN = 0.01
"""Depth behind the measured surface beyond which a point counts as hidden by it, metres (well
over the sensor's 1–2 mm noise at 0.45–0.7 m, and over the 3 mm voxels)."""
FINGER_FACE_SAMPLES = (6, 3)
"""Points over each finger's inner face along x (palm face to tip) and z (across the pad)."""


def hidden_finger_points(
    cloud: SceneCloud, rotations: np.ndarray, origins: np.ndarray, gripper: GripperSpec
) -> np.ndarray:
    """How many points of the fingers' inner faces lie in space the camera could not see.

    A point is hidden when it projects onto a valid depth pixel and lies more than
    :data:`OCCLUSION_MARGIN` behind the surface measured there: something the camera saw is in
    front of it, and what is behind that is unknown (most often the rest of the object).

    Args:
        cloud: from :func:`capture_cloud` (it keeps the depth image).
        rotations: (M, 3, 3) hands in the world.
        origins: (M, 3) their grasp origins, metres, world.
        gripper: the hand.

    Returns:
        (M, 2) int, hidden inner-face points of the −y and +y fingers.
    """
    if cloud.depth is None or cloud.intrinsics is None or cloud.camera_to_world is None:
        raise GrasptuneError("this cloud has no depth image (make it with capture_cloud)")
    nx, nz = FINGER_FACE_SAMPLES
    xs = np.linspace(gripper.finger_base_x, gripper.pad_length / 2, nx)
    zs = np.linspace(-gripper.pad_width / 2, gripper.pad_width / 2, nz)
    grid_x, grid_z = (a.ravel() for a in np.meshgrid(xs, zs, indexing="ij"))
    sides = np.array([-1.0, 1.0])[:, None] * (gripper.max_opening / 2)  # (2, 1): −y, +y finger
    local = np.stack(np.broadcast_arrays(grid_x, sides, grid_z), axis=-1)  # (2, K, 3) grasp frame
    world = origins[:, None, None] + np.einsum("mij,fkj->mfki", rotations, local)  # (M,2,K,3)
    pose = cloud.camera_to_world
    camera = (world - pose[:3, 3]) @ pose[:3, :3]  # (M, 2, K, 3) camera frame
    z = camera[..., 2]
    with np.errstate(invalid="ignore"):  # points at z <= 0 are masked out below
        u, v = (np.round(c).astype(np.int64) for c in project(camera, cloud.intrinsics))
    height, width = cloud.depth.shape
    inside = (z > 0) & (u >= 0) & (u < width) & (v >= 0) & (v < height)
    measured = np.zeros(z.shape)
    measured[inside] = cloud.depth[v[inside], u[inside]]
    hidden = inside & (measured > 0) & (z > measured + OCCLUSION_MARGIN)
    return hidden.sum(axis=-1)


def _drop_isolated(points: np.ndarray) -> np.ndarray:
    """The (N, 3) points with at least OUTLIER_NEIGHBOURS others within OUTLIER_RADIUS."""
    import open3d as o3d

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    _, kept = pcd.remove_radius_outlier(nb_points=OUTLIER_NEIGHBOURS + 1, radius=OUTLIER_RADIUS)
    return points[np.sort(np.asarray(kept, dtype=np.int64))]


def preprocess_cloud(
    cloud: SceneCloud, voxel: float = VOXEL, normal_radius: float = NORMAL_RADIUS
) -> SceneCloud:
    """Voxel-downsample and estimate normals oriented towards the camera.

    Args:
        cloud: a raw cloud from :func:`capture_cloud`.
        voxel: voxel size, metres (each occupied voxel becomes the mean of its points).
        normal_radius: neighbourhood radius of the normals, metres (at most 30 neighbours).

    Returns:
        A new :class:`SceneCloud` with ``normals`` set and ``voxel`` recorded.
    """
    import open3d as o3d

    if len(cloud.points) == 0:
        raise GrasptuneError("the scene cloud is empty: nothing to preprocess")
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(cloud.points))
    pcd = pcd.voxel_down_sample(voxel)
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=normal_radius, max_nn=30))
    pcd.orient_normals_towards_camera_location(cloud.camera)
    points = np.asarray(pcd.points, dtype=np.float64)
    normals = np.asarray(pcd.normals, dtype=np.float64)
    return replace(cloud, points=points, normals=normals, voxel=float(voxel))


def local_frames(cloud: SceneCloud, sample_index: np.ndarray, radius: float = FRAME_RADIUS):
    """GPG's local reference frames at the sampled points.

    M = Σ nnᵀ over the normals within ``radius`` of each sample; its eigenvector of the largest
    eigenvalue is the normal axis (oriented towards the camera), of the smallest the curvature
    axis (along which the surface bends least), and binormal = normal × curvature axis.

    Args:
        cloud: a preprocessed cloud (normals set).
        sample_index: (S,) int indices into ``cloud.points``.
        radius: neighbourhood radius, metres.

    Returns:
        (normal, binormal, curvature_axis), each (S, 3) float64 unit vectors, world frame.
    """
    from scipy.spatial import cKDTree

    points, normals = cloud.points, cloud.normals
    samples = points[sample_index]
    neighbours = cKDTree(points).query_ball_point(samples, radius)
    sizes = np.fromiter(map(len, neighbours), dtype=np.int64, count=len(samples))
    flat = np.concatenate(neighbours).astype(np.int64)  # every sample is its own neighbour
    owner = np.repeat(np.arange(len(samples)), sizes)
    outer = normals[flat, :, None] * normals[flat, None, :]  # (K, 3, 3)
    matrix = np.zeros((len(samples), 3, 3))
    np.add.at(matrix, owner, outer)  # (S, 3, 3): Σ nnᵀ per sample
    _, vectors = np.linalg.eigh(matrix)  # ascending eigenvalues, eigenvectors in columns
    normal, curvature = vectors[:, :, 2], vectors[:, :, 0]
    towards = cloud.camera - samples
    normal *= np.where(np.sum(normal * towards, axis=1) < 0, -1.0, 1.0)[:, None]
    binormal = np.cross(normal, curvature)
    return normal, binormal, curvature


def default_min_points(gripper: GripperSpec, voxel: float) -> int:
    """Half the points a flat surface crossing the pad-sized region holds: ceil(0.5 L H / s²)."""
    return int(np.ceil(0.5 * gripper.pad_length * gripper.pad_width / voxel**2))


def _corner_heights(rotations, origins, boxes) -> np.ndarray:
    """Lowest world z of the boxes' 8 corners for each hand: (M,)."""
    lo, hi = boxes[:, 0], boxes[:, 1]  # (B, 3)
    pick = np.array([[(c >> a) & 1 for a in range(3)] for c in range(8)], dtype=bool)  # (8, 3)
    corners = np.where(pick[None], hi[:, None], lo[:, None]).reshape(-1, 3)  # (8B, 3)
    return origins[:, 2] + (corners @ rotations[:, 2, :].T).min(axis=0)


def sample_candidates(
    cloud: SceneCloud,
    gripper: GripperSpec,
    rng: np.random.Generator,
    num_samples: int = 100,
    num_angles: int = 8,
    num_offsets: int = 7,
    depth_step: float = 0.005,
    start_clearance: float = 0.005,
    min_bite: float = 0.005,
    frame_radius: float = FRAME_RADIUS,
    table_clearance: float = 0.002,
    min_points: int | None = None,
    num_points: int = REGION_POINTS,
    table_z: float | None = None,
    deduplicate_poses: bool = True,
    approach_distance: float = APPROACH_DISTANCE,
    max_view_angle: float = MAX_APPROACH_VIEW_ANGLE,
    max_hidden_points: int | None = 0,
) -> Candidates:
    """GPG's hand search on a scene cloud (module docstring, step 4).

    Args:
        cloud: the scene cloud; preprocessed here (3 mm voxels, normals) when it has no normals.
        gripper: the hand; its collision boxes (palm, fingers) and closing region are used.
        rng: draws the samples and the closing-region resampling.
        num_samples: cloud points to grow hands from (all points when the cloud has fewer).
        num_angles: hand rotations about the curvature axis, evenly over [−π/2, π/2].
        num_offsets: finger placements along the closing axis y.
        depth_step: push step along the approach, metres.
        start_clearance: at the start the sample point lies this far beyond the fingertips, m.
        min_bite: a kept hand has the sample point at least this far behind the fingertips, m.
        frame_radius: neighbourhood of the local frames' Σ nnᵀ, metres.
        table_clearance: every palm/finger box corner must stay this far above the table, m.
        min_points: fewest cloud points in a kept closing region; default
            :func:`default_min_points` (18 for the Franka at 3 mm).
        num_points: P, points per resampled closing region.
        table_z: the table height, metres; default ``cloud.table_z``.
        deduplicate_poses: remove near-identical hands (5 mm, 15°).
        approach_distance: the hand comes in from this far back along −x (the pre-grasp pose
            of :func:`grasptune.sim.tabletop.execute_grasp`); a hand whose boxes would go below
            the table anywhere on that straight path is dropped. The corners move linearly, so
            checking the path's start is enough (its end is the kept pose). Without this, hands
            that approach from below the table's level are proposed and cannot be executed.
        max_view_angle: largest angle between the approach and the camera's viewing direction
            at the grasp, radians (80°). GPG's rotations about the curvature axis reach 90° from
            the normal, so at the silhouette a hand may come in from the object's far side,
            where its fingers meet faces the camera never saw. The training views obey the same
            limit (:data:`grasptune.learn.views.MAX_APPROACH_VIEW_ANGLE`).
        max_hidden_points: most points of a finger's inner face (of 18) that may lie in space
            the camera could not see (:func:`hidden_finger_points`); None turns the test off,
            and so does a cloud without a depth image. The cloud test only knows the surfaces
            the camera saw, so a finger may end inside the object's hidden side: measured over
            8 views each of the foam brick, mustard bottle and potted meat can, 32–38 % of
            the hands did, and requiring both inner faces in seen space kept 6–9 % of those
            against 40–74 % of the collision-free, force-closed (μ ≤ 0.5 on the true mesh)
            hands, with such a hand left in every view that had one
            (``benchmarks/learning.py``).

    Returns:
        :class:`Candidates`, possibly empty (M = 0) when no hand fits.

    Raises:
        GrasptuneError: on an empty cloud or invalid parameters.
    """
    if len(cloud.points) == 0:
        raise GrasptuneError(
            "the scene cloud is empty: no grasp candidates can be sampled "
            "(does the camera see the object?)"
        )
    if num_samples < 1 or num_angles < 1 or num_offsets < 1 or num_points < 1:
        raise GrasptuneError(
            "num_samples, num_angles, num_offsets and num_points must be at least 1, got "
            f"{num_samples}, {num_angles}, {num_offsets}, {num_points}"
        )
    if not depth_step > 0:
        raise GrasptuneError(f"depth_step must be positive, got {depth_step:g}")
    if cloud.normals is None:
        cloud = preprocess_cloud(cloud)
    table_z = cloud.table_z if table_z is None else float(table_z)
    spacing = cloud.voxel if cloud.voxel > 0 else VOXEL
    if min_points is None:
        min_points = default_min_points(gripper, spacing)
    boxes = gripper.boxes()
    # Fingers first: they are small, and `collides` stops at the first box that holds a point.
    collision = np.ascontiguousarray(boxes.collision[[1, 2, 0]])
    half_l, half_w = gripper.pad_length / 2, gripper.max_opening / 2

    # Samples and their local frames.
    n = len(cloud.points)
    sample_index = np.sort(rng.choice(n, size=min(num_samples, n), replace=False))
    normal, _, curvature = local_frames(cloud, sample_index, frame_radius)
    samples = cloud.points[sample_index]

    # Hand orientations: x = -normal turned about the curvature axis, z = curvature, y = z × x.
    angles = np.linspace(-np.pi / 2, np.pi / 2, num_angles) if num_angles > 1 else np.zeros(1)
    cos, sin = np.cos(angles)[None, :, None], np.sin(angles)[None, :, None]
    c = curvature[:, None, :]
    minus_n = -normal[:, None, :]
    x = minus_n * cos + np.cross(c, minus_n) * sin  # Rodrigues (−n ⊥ c)
    z = np.broadcast_to(c, x.shape)
    y = np.cross(z, x)
    rot = np.stack([x, y, z], axis=-1)  # (S, A, 3, 3), columns x, y, z

    # Finger placements: the sample point lies at y = -offset, 5 mm inside either finger at most.
    reach = max(half_w - 0.005, 0.0)
    offsets = np.linspace(-reach, reach, num_offsets) if num_offsets > 1 else np.zeros(1)

    # All hands: (S, A, O) flattened.
    s_count, a_count, o_count = len(samples), len(angles), len(offsets)
    hand_sample = np.repeat(np.arange(s_count), a_count * o_count)
    hand_angle = np.tile(np.repeat(np.arange(a_count), o_count), s_count)
    hand_offset = np.tile(offsets, s_count * a_count)
    rotations = rot.reshape(-1, 3, 3)[np.repeat(np.arange(s_count * a_count), o_count)]
    base = samples[hand_sample] + hand_offset[:, None] * rotations[:, :, 1]

    # Push along x: depth d puts the sample point at x = -d; start with it beyond the tips,
    # stop when it reaches the palm face (the palm would then hold it).
    d_start = -half_l - start_clearance
    d_stop = gripper.finger_length - half_l
    depths = d_start + depth_step * np.arange(int(np.floor((d_stop - d_start) / depth_step)) + 1)
    grid = build_grid(cloud.points, max(2.0 * spacing, 0.004))
    region_box = boxes.closing_region
    alive = np.arange(len(base))
    best_depth = np.full(len(base), np.nan)
    for depth in depths:
        if len(alive) == 0:
            break
        origins = base[alive] + depth * rotations[alive, :, 0]
        ok = _corner_heights(rotations[alive], origins, collision) >= table_z + table_clearance
        free = np.zeros(len(alive), dtype=bool)
        free[ok] = ~collides(grid, rotations[alive[ok]], origins[ok], collision)
        alive, origins = alive[free], origins[free]
        if len(alive) == 0:
            break
        if depth < -half_l + min_bite - 1e-12:
            continue  # the sample point is not yet `min_bite` between the pads
        counts = closing_regions(grid, rotations[alive], origins, region_box, 1, rng).counts
        best_depth[alive[counts >= min_points]] = depth

    found = np.flatnonzero(np.isfinite(best_depth))
    rotations, depth_of = rotations[found], best_depth[found]
    origins = base[found] + depth_of[:, None] * rotations[:, :, 0]
    start = origins - approach_distance * rotations[:, :, 0]
    reachable = _corner_heights(rotations, start, collision) >= table_z + table_clearance
    viewing = origins - cloud.camera
    viewing /= np.linalg.norm(viewing, axis=1, keepdims=True)
    reachable &= np.einsum("mi,mi->m", rotations[:, :, 0], viewing) >= np.cos(max_view_angle)
    if max_hidden_points is not None and cloud.depth is not None and reachable.any():
        hidden = hidden_finger_points(cloud, rotations[reachable], origins[reachable], gripper)
        reachable[np.flatnonzero(reachable)[hidden.max(axis=1) > max_hidden_points]] = False
    found, rotations, depth_of = found[reachable], rotations[reachable], depth_of[reachable]
    origins = origins[reachable]
    regions = closing_regions(grid, rotations, origins, region_box, num_points, rng)
    keep = np.arange(len(found))
    if deduplicate_poses and len(found) > 1:
        keep = deduplicate(
            rotations, origins, 1.0 - regions.asymmetry_weight, DEDUP_DISTANCE, DEDUP_ANGLE
        )
    hands = found[keep]
    return Candidates(
        poses=poses_from(rotations[keep], origins[keep]),
        points=regions.points[keep],
        counts=regions.counts[keep].astype(np.int64),
        sample_index=sample_index[hand_sample[hands]],
        angles=angles[hand_angle[hands]],
        offsets=hand_offset[hands],
        depths=depth_of[keep],
        asymmetry_weight=regions.asymmetry_weight[keep],
        width=float(gripper.max_opening),
        centroids=points_in_frames(
            cloud.points.mean(axis=0), rotations[keep], origins[keep]
        ).astype(np.float32),
    )
