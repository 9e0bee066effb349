"""Grasp candidates on a scene cloud: GPG's hand search (atenpas/gpg, used by PointNetGPD's online
demo), whole-array numpy over all hands.

Frames: the cloud is in a table frame (:mod:`grasptune.plan.cloud`: metres, z up, the table the
plane z = ``table_z``). Grasp frame (``DESIGN.md``): origin at the centre of the closing region, x
the approach (palm → object), y the closing axis, z = x × y.

:func:`sample_candidates`:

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

from typing import NamedTuple

import numpy as np

from grasptune.constants import APPROACH_DISTANCE, MAX_APPROACH_VIEW_ANGLE
from grasptune.defaults import REGION_POINTS
from grasptune.errors import GrasptuneError
from grasptune.geometry.closing_region import closing_regions
from grasptune.geometry.collision import collides
from grasptune.geometry.dedup import deduplicate
from grasptune.geometry.point_grid import build_grid
from grasptune.geometry.rotations import points_in_frames, poses_from
from grasptune.gripper import GripperSpec
from grasptune.plan.cloud import VOXEL, SceneCloud, preprocess_cloud
from grasptune.sensing.camera import project

#: Radius of the Σ nnᵀ neighbourhood of the local frames, metres (GPG ``nn_radius``).
FRAME_RADIUS = 0.01

#: Duplicate tolerance of the candidates: origin distance (metres) and rotation angle (radians).
DEDUP_DISTANCE = 0.005
DEDUP_ANGLE = float(np.deg2rad(15.0))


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


OCCLUSION_MARGIN = 0.01
"""Depth behind the measured surface beyond which a point counts as hidden by it, metres (well
over the sensor's 1–2 mm noise at 0.45–0.7 m, and over the 3 mm voxels)."""
FINGER_FACE_SAMPLES = (6, 3)
"""Points over each face of a finger tested along x (palm face to tip) and z (across the pad)."""


def hidden_finger_points(
    cloud: SceneCloud, rotations: np.ndarray, origins: np.ndarray, gripper: GripperSpec
) -> np.ndarray:
    """How many points of the fingers' inner and outer faces lie in space the camera could not
    see.

    A point is hidden when it projects onto a valid depth pixel and lies more than
    :data:`OCCLUSION_MARGIN` behind the surface measured there: something the camera saw is in
    front of it, and what is behind that is unknown (most often the rest of the object). The
    outer faces count because a finger whose inner face lies just behind a seen face (within the
    margin: a hand closing along that face's normal with the face just inside the finger) has
    its body in the object's unseen inside.

    Args:
        cloud: a cloud made from a depth image (it keeps the image).
        rotations: (M, 3, 3) hands in the world.
        origins: (M, 3) their grasp origins, metres, world.
        gripper: the hand.

    Returns:
        (M, 2) int, hidden points of the −y and +y fingers (of 2 × 18 each).
    """
    if cloud.depth is None or cloud.intrinsics is None or cloud.camera_to_world is None:
        raise GrasptuneError("this cloud has no depth image (make it with cloud_from_depth)")
    nx, nz = FINGER_FACE_SAMPLES
    xs = np.linspace(gripper.finger_base_x, gripper.pad_length / 2, nx)
    zs = np.linspace(-gripper.pad_width / 2, gripper.pad_width / 2, nz)
    grid_x, grid_z = (a.ravel() for a in np.meshgrid(xs, zs, indexing="ij"))
    # Each finger's inner face and outer face: a finger whose inner face lies just behind a
    # surface the camera saw (within the margin) has its body deep in the unseen side.
    faces_y = np.array([0.0, gripper.finger_thickness]) + gripper.max_opening / 2
    grid_x, grid_z = np.tile(grid_x, 2), np.tile(grid_z, 2)
    grid_y = np.repeat(faces_y, nx * nz)
    sides = np.array([-1.0, 1.0])[:, None] * grid_y  # (2, K): −y, +y finger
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
            limit (:data:`grasptune.constants.MAX_APPROACH_VIEW_ANGLE`).
        max_hidden_points: most points of a finger's inner and outer faces (of 36) that may
            lie in space the camera could not see (:func:`hidden_finger_points`); None turns
            the test off,
            and so does a cloud without a depth image. The cloud test only knows the surfaces
            the camera saw, so a finger may end inside the object's hidden side: measured over
            8 views each of the foam brick, mustard bottle and potted meat can, 32–38 % of
            the hands did, and requiring both fingers' inner and outer faces in seen space
            (inner faces alone give the same shares to the percent) kept 6–9 % of those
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
