"""Ranked grasps for what a depth camera sees: the one online grasping path.

:class:`GraspPlanner` turns one view (a depth image with its intrinsics, or a point cloud) into
grasps ranked by a scorer (the grasp network, or force closure on a known mesh), in the camera's
frame and, given the camera's pose, in the robot base's frame. The evaluation's trials, the
training's table views, ``grasptune plan`` and the Python API all go through
:func:`view_candidates` and :meth:`GraspPlanner.plan_cloud`.

Frames (metres): the camera frame is OpenCV (x right, y down, z forward); the base frame is the
robot's, given by ``camera_to_base``; the hand search runs in a *table frame* with z along the
table's normal (:mod:`grasptune.plan.cloud`), built from the table plane:

* given (``table=``, a plane in the base frame when a camera pose is given, else in the camera
  frame), or found by RANSAC (``"auto"``; with a camera pose the plane must be within 30° of the
  base's +z), or absent (``"none"``: nothing below the hand is checked, e.g. a handheld object);
* with the table given as the base's z = h plane and a camera pose, the table frame is the base
  frame moved up by h, exactly the simulator's world when h = 0.

Each grasp comes with its pre-grasp pose (the grasp moved back :data:`APPROACH_DISTANCE` along
its −x: the hand starts there and moves in along the approach, as the simulator executes it),
its width (the object's extent between the pads along the closing axis, where the fingers
stop), and its two contacts (the middle of the object points each pad meets first).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from grasptune import defaults
from grasptune.constants import APPROACH_DISTANCE
from grasptune.errors import GrasptuneError
from grasptune.geometry.plane import Plane
from grasptune.geometry.rotations import pregrasp_pose
from grasptune.gripper import GripperSpec, load_gripper
from grasptune.plan.candidates import Candidates, sample_candidates
from grasptune.plan.cloud import (
    EmptySceneError,
    SceneCloud,
    TableTiltError,
    cloud_from_points,
    find_table,
    preprocess_cloud,
)
from grasptune.plan.scoring import KnownObject, Scorer
from grasptune.sensing.camera import (
    GL_FROM_CV,
    Intrinsics,
    check_camera_in_metres,
    check_rigid,
    invert_rigid,
    pixel_rays,
)
from grasptune.sensing.sensor import SensorModel

NUM_SAMPLES = defaults.VIEW_SAMPLES
"""Cloud points GPG grows hands from per view
(:func:`grasptune.plan.candidates.sample_candidates`)."""

CONTACT_BAND = 0.002
"""A pad's contact is the middle of the closing-region points within this distance (metres) of
the region's extreme along the closing axis on that pad's side."""

TABLE_CHOICES = ("auto", "none")

LEVEL_TILT = float(np.deg2rad(5.0))
"""With a camera pose, a table found tilted more than this from the base's +z gets a note (a
robot's table is level to a few degrees; more points to wrong intrinsics or a wrong pose); a
mix-up of the pose (:func:`_pose_mix_up`) this level is always named."""


def view_candidates(
    cloud: SceneCloud,
    gripper: GripperSpec,
    rng: np.random.Generator,
    num_samples: int = NUM_SAMPLES,
    approach_distance: float = APPROACH_DISTANCE,
) -> Candidates | None:
    """The hand candidates of one view: 3 mm voxels and normals when the cloud has none
    (:func:`grasptune.plan.cloud.preprocess_cloud`), then GPG's hand search.

    Args:
        cloud: the view's object points, table frame.
        gripper: the hand.
        rng: draws GPG's samples and the closing-region resampling.
        num_samples: cloud points to grow hands from.
        approach_distance: the pre-grasp stand-off whose path must clear the table, metres.

    Returns:
        The candidates, or None when the view has too few points for any hand.
    """
    if cloud.voxel == 0:
        cloud = preprocess_cloud(cloud)
    try:
        return sample_candidates(
            cloud, gripper, rng, num_samples=num_samples, approach_distance=approach_distance
        )
    except GrasptuneError:
        return None


def grasp_widths_and_contacts(region_points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Where each grasp's pads stop and touch, from its closing region.

    Args:
        region_points: (M, P, 3) float, metres, grasp frame: each grasp's closing region.

    Returns:
        widths: (M,) float64, metres, the region's extent along the closing axis y.
        contacts: (M, 2, 3) float64, metres, grasp frame: the −y and +y pads' contacts.
    """
    points = np.asarray(region_points, dtype=np.float64).reshape(-1, *np.shape(region_points)[-2:])
    if len(points) == 0:
        return np.zeros(0), np.zeros((0, 2, 3))
    y = points[..., 1]
    low, high = y.min(axis=1), y.max(axis=1)
    contacts = np.empty((len(points), 2, 3))
    for side, (edge, near) in enumerate(
        ((low, y <= low[:, None] + CONTACT_BAND), (high, y >= high[:, None] - CONTACT_BAND))
    ):
        weight = near.astype(np.float64)
        middle = np.einsum("mp,mpi->mi", weight, points) / weight.sum(axis=1, keepdims=True)
        contacts[:, side] = middle
        contacts[:, side, 1] = edge
    return high - low, contacts


@dataclass(frozen=True)
class PlannedGrasps:
    """A view's grasps, best first (K of them), camera frame unless named otherwise.

    Attributes:
        poses: (K, 4, 4) float64 grasp-to-camera poses, metres (x approach, y closing).
        pregrasp_poses: (K, 4, 4) the poses the hand starts from, camera frame.
        widths: (K,) float64, metres, the object's extent between the pads.
        contacts: (K, 2, 3) float64, metres, camera frame: the −y and +y pads' contacts.
        scores: (K,) float64, the scorer's values (higher is better).
        candidate_index: (K,) int64, each grasp's index among the view's candidates.
        num_candidates: candidates the view had (before taking the top K).
        gripper: the gripper's name.
        camera_to_base: (4, 4) the camera's pose in the base frame, or None.
        table: the table plane in the camera frame, or None without a table.
        table_to_camera: (4, 4) the table frame's pose in the camera frame.
        seconds: time per step (cloud, candidates, scoring, total), seconds.
        cloud: the view's object points (table frame), for drawing.
        candidates: every candidate of the view (table frame), or None.
        notes: what the user should know about the view (a tilted table, an empty scene).
        one_sided: (K,) bool, a pad's contact lies on a surface that faces away from that pad
            (the seen surface's normal there is within 60° of the other pad's direction): the
            view saw only the near side there, e.g. one face of a box between the pads, so the
            width and that contact do not say where the pad stops.
    """

    poses: np.ndarray
    pregrasp_poses: np.ndarray
    widths: np.ndarray
    contacts: np.ndarray
    scores: np.ndarray
    candidate_index: np.ndarray
    num_candidates: int
    gripper: str
    camera_to_base: np.ndarray | None
    table: Plane | None
    table_to_camera: np.ndarray
    seconds: dict[str, float] = field(default_factory=dict)
    cloud: SceneCloud | None = None
    candidates: Candidates | None = None
    notes: tuple[str, ...] = ()
    one_sided: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))

    def __len__(self) -> int:
        return len(self.poses)

    def _to_base(self, poses: np.ndarray) -> np.ndarray | None:
        return None if self.camera_to_base is None else self.camera_to_base @ poses

    @property
    def poses_base(self) -> np.ndarray | None:
        """(K, 4, 4) grasp-to-base poses, or None without a camera pose."""
        return self._to_base(self.poses)

    @property
    def pregrasp_poses_base(self) -> np.ndarray | None:
        """(K, 4, 4) pre-grasp poses in the base frame, or None without a camera pose."""
        return self._to_base(self.pregrasp_poses)

    @property
    def contacts_base(self) -> np.ndarray | None:
        """(K, 2, 3) contacts in the base frame, metres, or None without a camera pose."""
        if self.camera_to_base is None:
            return None
        return self.contacts @ self.camera_to_base[:3, :3].T + self.camera_to_base[:3, 3]

    def cloud_camera(self) -> np.ndarray:
        """(N, 3) the view's object points in the camera frame, metres (empty without one)."""
        if self.cloud is None:
            return np.zeros((0, 3))
        pose = self.table_to_camera
        return self.cloud.points @ pose[:3, :3].T + pose[:3, 3]


class GraspPlanner:
    """Ranks the grasps of one view by a scorer.

    Args:
        model: the grasp network: a model file path, a loaded model
            (:func:`grasptune.load_model`), or None for the shipped base model; ignored when
            ``scorer`` is given.
        gripper: a built-in gripper name, a YAML spec path, or a :class:`GripperSpec`.
        scorer: any :class:`~grasptune.plan.scoring.Scorer` (e.g. force closure on a known
            mesh) instead of the network.
        num_samples: cloud points GPG grows hands from per view.
        sensor: the depth noise model whose σ sets the table margin (``d435``, ``d415``,
            ``ideal``, or a :class:`~grasptune.sensing.sensor.SensorModel`).
    """

    def __init__(
        self,
        model: Any = None,
        gripper: str | Path | GripperSpec = defaults.GRIPPER,
        *,
        scorer: Scorer | None = None,
        num_samples: int = NUM_SAMPLES,
        sensor: str | SensorModel = defaults.SENSOR,
    ):
        from grasptune.sensing.sensor import get_sensor

        if num_samples < 1:
            raise GrasptuneError(f"num_samples must be at least 1, got {num_samples}")
        self.gripper = gripper if isinstance(gripper, GripperSpec) else load_gripper(gripper)
        self.sensor = get_sensor(sensor) if isinstance(sensor, str) else sensor
        self.num_samples = int(num_samples)
        if scorer is None:
            scorer = network_scorer(model, self.gripper.name)
        self.scorer = scorer

    def plan(
        self,
        *,
        depth: np.ndarray | None = None,
        intrinsics: Intrinsics | None = None,
        cloud: np.ndarray | None = None,
        normals: np.ndarray | None = None,
        camera_pose: np.ndarray | None = None,
        table: str | Plane | np.ndarray = defaults.PLAN_TABLE,
        crop_box: np.ndarray | None = None,
        mask: np.ndarray | None = None,
        top: int | None = defaults.PLAN_TOP,
        seed: int = defaults.SEED,
        rng: np.random.Generator | None = None,
        known: KnownObject | None = None,
    ) -> PlannedGrasps:
        """Ranked grasps of one view.

        Args:
            depth: (H, W) float depth along the optical axis, metres, 0 where invalid; with
                ``intrinsics``. Or:
            cloud: (N, 3) float points, metres, camera frame (OpenCV), with optional
                ``normals`` (N, 3).
            camera_pose: (4, 4) camera-to-base pose (OpenCV camera frame), metres; the grasps
                are then also given in the base frame.
            table: ``"auto"`` (RANSAC), ``"none"``, a :class:`Plane`, or (4,) plane
                coefficients (a, b, c, d) of a x + b y + c z + d = 0; in the base frame with a
                camera pose, else in the camera frame.
            crop_box: (2, 3) min and max corners, metres, base frame with a camera pose, else
                camera frame: only points inside are grasped.
            mask: (H, W) bool pixels to use (depth input only).
            top: keep the K best grasps (None: all).
            seed: seeds the table RANSAC, GPG's samples and the region resampling.
            rng: draws GPG's samples and the region resampling instead of ``seed`` (e.g. to
                continue the stream a simulated view was rendered with).
            known: the true object (mesh and pose in the table frame), for reference scorers.

        Returns:
            The grasps; none, with a note, when no object point is left in the view (an empty
            table: the end of a picking loop, not an error).

        Raises:
            GrasptuneError: on inconsistent or invalid input (one line), among it a crop box
                that holds no measured point.
        """
        started = time.perf_counter()
        if (depth is None) == (cloud is None):
            raise GrasptuneError("give a depth image (with its intrinsics) or a point cloud")
        if top is not None and top < 1:
            raise GrasptuneError(f"top must be at least 1, got {top}")
        if camera_pose is not None:
            camera_pose = np.asarray(camera_pose, dtype=float)
            if camera_pose.shape != (4, 4):
                raise GrasptuneError(f"the camera pose must be 4 x 4, got {camera_pose.shape}")
            check_rigid(camera_pose[None], "camera pose")
            check_camera_in_metres(camera_pose)
        image = None
        if depth is not None:
            if intrinsics is None:
                raise GrasptuneError("a depth image needs its camera intrinsics")
            image, points, masked = _depth_points(depth, intrinsics, mask)
            point_normals = None
        else:
            if mask is not None:
                raise GrasptuneError("a pixel mask applies to a depth image, not to a point cloud")
            points, point_normals = _cloud_points(cloud, normals)
            masked = None
        rng = np.random.default_rng(seed) if rng is None else rng
        # The table is found among all valid pixels: an object mask leaves too little of it.
        plane_input = _table_plane(table, points, camera_pose, seed)  # input frame
        notes = []
        if isinstance(table, str) and plane_input is not None and camera_pose is not None:
            tilt = plane_input.tilt()
            if tilt > LEVEL_TILT:
                mix_up = _pose_mix_up(points, camera_pose, seed, within=LEVEL_TILT)
                notes.append(
                    f"the table found is tilted {np.rad2deg(tilt):.0f}° from the base's +z"
                    + (f"; with {mix_up} it is level" if mix_up else "")
                    + ": if the robot's table is level, check the intrinsics, the depth scale "
                    "and the camera pose (or give the table plane, --table)"
                )
        if masked is not None:
            points = points[masked]
        input_to_camera = np.eye(4) if camera_pose is None else invert_rigid(camera_pose)
        if plane_input is None:
            table_to_input, table_z = np.eye(4), -np.inf
        else:
            table_to_input, table_z = _table_frame(plane_input), 0.0
        table_to_camera = input_to_camera @ table_to_input
        camera_to_table = invert_rigid(table_to_camera)
        crop_to_table = None if crop_box is None else invert_rigid(table_to_input)
        plane_camera = None
        if plane_input is not None:
            plane_camera = Plane(table_to_camera[:3, 3].copy(), table_to_camera[:3, 2].copy())
        try:
            scene = cloud_from_points(
                points,
                camera_to_table,
                self.sensor,
                normals=point_normals,
                table_z=table_z,
                crop_half=None,
                crop_box=crop_box,
                crop_to_world=crop_to_table,
                depth_image=image,
                intrinsics=intrinsics if image is not None else None,
            )
        except EmptySceneError as exc:  # nothing to pick: no grasp, not bad input
            planned = _no_grasps(self.gripper.name, camera_pose, plane_camera, table_to_camera)
            planned.seconds["total"] = time.perf_counter() - started
            return replace(planned, notes=(*notes, str(exc)))
        seconds = {"cloud": time.perf_counter() - started}
        planned = self.plan_cloud(
            scene,
            rng,
            table_to_camera=table_to_camera,
            camera_to_base=camera_pose,
            table=plane_camera,
            top=top,
            known=known,
        )
        planned.seconds.update(seconds)
        planned.seconds["total"] = time.perf_counter() - started
        return replace(planned, notes=(*planned.notes, *notes))

    def plan_cloud(
        self,
        cloud: SceneCloud,
        rng: np.random.Generator,
        *,
        table_to_camera: np.ndarray | None = None,
        camera_to_base: np.ndarray | None = None,
        table: Plane | None = None,
        top: int | None = None,
        known: KnownObject | None = None,
    ) -> PlannedGrasps:
        """Ranked grasps of a view's cloud in its table frame (a simulated view's world).

        Args:
            cloud: the object points, table frame (:mod:`grasptune.plan.cloud`).
            rng: draws GPG's samples and the region resampling.
            table_to_camera: (4, 4) the table frame in the camera frame; default the inverse of
                the cloud's camera pose (then the camera frame is the cloud's camera).
            camera_to_base: (4, 4) the camera in the base frame, or None.
            table: the table plane in the camera frame (recorded only).
            top: keep the K best (None: all).
            known: the true object, table frame, for reference scorers.
        """
        tick = time.perf_counter()
        if table_to_camera is None:
            if cloud.camera_to_world is None:
                raise GrasptuneError("the cloud has no camera pose; give table_to_camera")
            table_to_camera = invert_rigid(cloud.camera_to_world)
        if cloud.voxel == 0:
            cloud = preprocess_cloud(cloud)  # once: the hand search and one_sided read it
        candidates = view_candidates(cloud, self.gripper, rng, self.num_samples)
        found = time.perf_counter()
        if candidates is None or len(candidates) == 0:
            scores, order = np.zeros(0), np.zeros(0, dtype=np.int64)
        else:
            scores = np.asarray(self.scorer(candidates, known), dtype=np.float64)
            order = np.argsort(-scores, kind="stable")
        if top is not None:
            order = order[:top]
        seconds = {"candidates": found - tick, "scoring": time.perf_counter() - found}
        poses_table = np.zeros((0, 4, 4)) if candidates is None else candidates.poses[order]
        widths, contacts = (
            (np.zeros(0), np.zeros((0, 2, 3)))
            if candidates is None
            else grasp_widths_and_contacts(candidates.points[order])
        )
        poses = table_to_camera @ poses_table
        contacts_table = (
            np.einsum("kij,ksj->ksi", poses_table[:, :3, :3], contacts)
            + poses_table[:, None, :3, 3]
        )
        contacts_camera = contacts_table @ table_to_camera[:3, :3].T + table_to_camera[:3, 3]
        one_sided = _one_sided(cloud, poses_table[:, :3, 1], contacts_table)
        return PlannedGrasps(
            poses=poses,
            pregrasp_poses=pregrasp_pose(poses),
            widths=widths,
            contacts=contacts_camera,
            scores=scores[order] if len(scores) else np.zeros(0),
            candidate_index=order.astype(np.int64),
            num_candidates=0 if candidates is None else len(candidates),
            gripper=self.gripper.name,
            camera_to_base=None if camera_to_base is None else np.asarray(camera_to_base),
            table=table,
            table_to_camera=np.asarray(table_to_camera, dtype=float),
            seconds=seconds,
            cloud=cloud,
            candidates=candidates,
            one_sided=one_sided,
        )


#: A pad's contact is one-sided where the surface's normal there points this much (cosine)
#: towards the other pad (60°).
ONE_SIDED_COSINE = 0.5


def _one_sided(cloud: SceneCloud, closing: np.ndarray, contacts: np.ndarray) -> np.ndarray:
    """(K,) bool :attr:`PlannedGrasps.one_sided` of K grasps.

    Args:
        cloud: the view's preprocessed cloud (normals towards the camera), table frame.
        closing: (K, 3) the grasps' closing axes (+y), table frame.
        contacts: (K, 2, 3) their −y and +y contacts, metres, table frame.
    """
    if len(closing) == 0 or cloud.normals is None:
        return np.zeros(len(closing), dtype=bool)
    from scipy.spatial import cKDTree

    nearest = cKDTree(cloud.points).query(contacts.reshape(-1, 3))[1]
    normals = cloud.normals[nearest].reshape(-1, 2, 3)
    along = np.einsum("ksi,ki->ks", normals, closing)  # each normal along +y
    return (along[:, 0] > ONE_SIDED_COSINE) | (along[:, 1] < -ONE_SIDED_COSINE)


def _no_grasps(gripper: str, camera_to_base, table, table_to_camera) -> PlannedGrasps:
    """A view's plan without grasps (no object point in it)."""
    return PlannedGrasps(
        poses=np.zeros((0, 4, 4)),
        pregrasp_poses=np.zeros((0, 4, 4)),
        widths=np.zeros(0),
        contacts=np.zeros((0, 2, 3)),
        scores=np.zeros(0),
        candidate_index=np.zeros(0, dtype=np.int64),
        num_candidates=0,
        gripper=gripper,
        camera_to_base=None if camera_to_base is None else np.asarray(camera_to_base),
        table=table,
        table_to_camera=np.asarray(table_to_camera, dtype=float),
    )


def network_scorer(model: Any = None, gripper: str | None = None):
    """The :class:`~grasptune.plan.scoring.NetworkScorer` of a model path, a loaded model
    (:class:`grasptune.learn.model.LoadedModel` or the network itself), or the base model;
    a model file trained for another gripper than ``gripper`` (a name) is refused."""
    from grasptune.learn.model import LoadedModel, load_default_or
    from grasptune.plan.scoring import NetworkScorer

    if model is None or isinstance(model, str | Path):
        model = load_default_or(model)
    if isinstance(model, LoadedModel):
        trained_for = model.meta.get("gripper")
        if gripper is not None and trained_for not in (None, gripper):
            raise GrasptuneError(
                f"{model.path} was trained for gripper '{trained_for}', not '{gripper}'; give "
                f"a model of that gripper or --gripper {trained_for}"
            )
        return NetworkScorer(model.model, name=str(model.path))
    if not hasattr(model, "config"):
        raise GrasptuneError(
            f"model must be a model file, grasptune.load_model(...) or None, got {type(model)}"
        )
    return NetworkScorer(model)


def _depth_points(
    depth, intrinsics: Intrinsics, mask
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Checked depth (H, W) metres, its valid pixels' (N, 3) camera-frame points, and (N,) bool
    of those inside ``mask`` (None without a mask)."""
    from grasptune.sensing.camera import MAX_METRES, MIN_MEDIAN_DEPTH

    depth = np.asarray(depth)
    if depth.dtype.kind in "iub":
        raise GrasptuneError(
            f"the depth image holds {depth.dtype} counts; give float metres (counts times the "
            "depth scale, e.g. depth * 0.001 for millimetres), or read the file with "
            "grasptune.read_view"
        )
    depth = depth.astype(np.float64)
    if depth.ndim != 2 or depth.shape != (intrinsics.height, intrinsics.width):
        raise GrasptuneError(
            f"the depth image is {' x '.join(map(str, depth.shape[::-1]))} pixels but the "
            f"intrinsics say {intrinsics.width} x {intrinsics.height}"
        )
    bad = int(np.count_nonzero(~np.isfinite(depth)))
    if bad:
        raise GrasptuneError(
            f"the depth image has {bad:,} NaN or infinite pixels; invalid pixels must be 0 "
            "(e.g. numpy.nan_to_num(depth, nan=0, posinf=0))"
        )
    if (depth < 0).any():
        raise GrasptuneError("the depth image has negative values; invalid pixels must be 0")
    valid = depth > 0
    if not valid.any():
        raise GrasptuneError("the depth image has no valid pixel (all 0)")
    median = float(np.median(depth[valid]))
    if not MIN_MEDIAN_DEPTH <= median <= MAX_METRES:
        raise GrasptuneError(
            f"the median depth is {median:.4g} m; depth must be in metres along the optical axis"
        )
    masked = None
    if mask is not None:
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != depth.shape:
            shape = " x ".join(map(str, mask.shape[::-1]))
            raise GrasptuneError(
                f"the mask is {shape} pixels, the depth image {depth.shape[1]} x {depth.shape[0]}"
            )
        masked = mask[valid]
        if not masked.any():
            raise GrasptuneError("the mask covers no valid depth pixel")
    return depth, depth[valid][:, None] * pixel_rays(intrinsics)[valid], masked


def _cloud_points(cloud, normals) -> tuple[np.ndarray, np.ndarray | None]:
    """Checked (N, 3) camera-frame points (and normals) of a cloud input."""
    points = np.asarray(cloud, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise GrasptuneError(f"the cloud must be N x 3 points, got shape {points.shape}")
    if not np.isfinite(points).all():
        raise GrasptuneError("the point cloud has NaN or infinite coordinates; drop those points")
    returned = np.any(points != 0.0, axis=1)  # (0, 0, 0): an organised cloud's missing pixel
    if not returned.all():
        points = points[returned]
        normals = None if normals is None else np.asarray(normals)[returned]
    if len(points) == 0:
        raise GrasptuneError("the point cloud is empty")
    if normals is not None:
        normals = np.asarray(normals, dtype=np.float64)
        if normals.shape != points.shape or not np.isfinite(normals).all():
            raise GrasptuneError("the normals must be finite and as many as the points (N x 3)")
        length = np.linalg.norm(normals, axis=1, keepdims=True)
        if (length < 1e-9).any():
            raise GrasptuneError("some normals have zero length")
        normals = normals / length
    if (points[:, 2] <= 0).any():
        raise GrasptuneError(
            "some cloud points are behind the camera (z <= 0): give the cloud in the camera "
            "frame (OpenCV: x right, y down, z forward)"
        )
    return points, normals


def _table_plane(table, points: np.ndarray, camera_pose, seed: int) -> Plane | None:
    """The table plane in the input frame (base with a camera pose, else camera), or None."""
    if isinstance(table, str):
        if table not in TABLE_CHOICES:
            raise GrasptuneError(
                f"table must be auto, none or plane coefficients a,b,c,d, got {table!r}"
            )
        if table == "none":
            return None
        if camera_pose is None:
            return find_table(points, np.zeros(3), seed=seed)
        try:
            return _table_in_base(points, camera_pose, seed)
        except TableTiltError as exc:
            mix_up = _pose_mix_up(points, camera_pose, seed, within=exc.tilt)
            if mix_up is None and exc.tilt > np.pi / 2:  # upside down: the pose, not the table
                raise TableTiltError(
                    f"with this camera pose the view's largest plane faces down (tilted "
                    f"{np.rad2deg(exc.tilt):.0f}° from the base's +z): check the camera pose "
                    "(camera-to-base of the optical frame: x right, y down, z forward)",
                    exc.tilt,
                ) from None
            if mix_up is None:
                raise
            raise TableTiltError(
                f"with this camera pose the largest plane in the view is tilted "
                f"{np.rad2deg(exc.tilt):.0f}° from the base's +z, and with {mix_up} it is "
                "level: give the camera-to-base pose of the optical frame (x right, y down, "
                "z forward)",
                exc.tilt,
            ) from None
    if isinstance(table, Plane):
        plane = table
    else:
        coefficients = np.asarray(table, dtype=float).reshape(-1)
        if coefficients.shape != (4,) or not np.isfinite(coefficients).all():
            raise GrasptuneError("a table plane needs 4 finite coefficients a, b, c, d")
        normal = coefficients[:3]
        length = float(np.linalg.norm(normal))
        if length < 1e-9:
            raise GrasptuneError("the table plane's normal (a, b, c) is zero")
        normal = normal / length
        plane = Plane(-coefficients[3] / length * normal, normal)
    normal = np.asarray(plane.normal, dtype=float)
    viewpoint = np.zeros(3) if camera_pose is None else camera_pose[:3, 3]
    if np.dot(viewpoint - plane.point, normal) < 0:
        normal = -normal  # the table's normal points to the camera's side
    plane = Plane(np.asarray(plane.point, dtype=float), normal)
    _check_given_table(points, camera_pose, plane)
    return plane


#: A given table plane is refused when fewer than this share of the view lies on it (within
#: GIVEN_TABLE_BAND) and the view lies beyond it or the camera looks away from it.
GIVEN_TABLE_ON = 0.05
GIVEN_TABLE_BAND = 0.01
#: ... "beyond it": more than this share of the points lies over GIVEN_TABLE_BAND below it.
GIVEN_TABLE_BELOW = 0.1


def _check_given_table(points: np.ndarray, camera_pose, plane: Plane) -> None:
    """Refuse a given table plane that the view cannot be standing on: almost nothing lies on
    it, and most of the view lies below it or the camera looks away from it (a camera pose
    given the wrong way round, or of the wrong frame, or the plane in the wrong frame). A view
    cropped to the object (no table pixels), seen from above the plane, passes.

    Args:
        points: (N, 3) camera-frame points, metres.
        camera_pose: (4, 4) camera-to-base, or None (the plane is in the camera frame).
        plane: the plane in that frame, normal towards the camera.
    """
    pose = np.eye(4) if camera_pose is None else camera_pose
    world = points @ pose[:3, :3].T + pose[:3, 3]
    height = (world - plane.point) @ plane.normal
    on = float(np.mean(np.abs(height) < GIVEN_TABLE_BAND))
    below = float(np.mean(height < -GIVEN_TABLE_BAND))
    looks_away = float(pose[:3, 2] @ plane.normal) > 0.0
    if on < GIVEN_TABLE_ON and (below > GIVEN_TABLE_BELOW or looks_away):
        frame = "base" if camera_pose is not None else "camera"
        why = (
            f"{below:.0%} of the view lies below it"
            if below > GIVEN_TABLE_BELOW
            else "the camera looks away from it"
        )
        raise GrasptuneError(
            f"the table plane given ({frame} frame) cannot be the view's: {on:.0%} of the "
            f"points lie within {GIVEN_TABLE_BAND * 100:.0f} cm of it and {why}; check the "
            "plane and the camera pose (camera-to-base of the optical frame: x right, y down, "
            "z forward)"
        )


#: (4, 4) a ROS camera body frame (``camera_link``: x forward, y left, z up) from its optical
#: frame (``camera_*_optical_frame``: x right, y down, z forward).
LINK_FROM_OPTICAL = np.array(
    [[0.0, 0.0, 1.0, 0.0], [-1.0, 0.0, 0.0, 0.0], [0.0, -1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
)


def _table_in_base(points: np.ndarray, camera_pose: np.ndarray, seed: int) -> Plane:
    """The table plane, base frame, of (N, 3) camera-frame points seen from ``camera_pose``."""
    frame_points = points @ camera_pose[:3, :3].T + camera_pose[:3, 3]
    return find_table(frame_points, camera_pose[:3, 3], seed=seed, up=np.array([0.0, 0.0, 1.0]))


def _quaternion_reordered(pose: np.ndarray) -> np.ndarray:
    """``pose`` with its rotation's quaternion (x, y, z, w) read as (w, x, y, z): the pose a
    file meant whose quaternion was written scalar first."""
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(pose[:3, :3]).as_quat()
    reordered = pose.copy()
    reordered[:3, :3] = Rotation.from_quat([y, z, w, x]).as_matrix()
    return reordered


def _pose_mix_up(
    points: np.ndarray, camera_pose: np.ndarray, seed: int, within: float
) -> str | None:
    """Which usual mix-up of a camera pose makes the view's largest plane most level in the
    base frame, in words, or None: accepted as the table and tilted at most half of ``within``
    (radians, the given pose's tilt) or at most :data:`LEVEL_TILT`."""
    mix_ups = (
        ("its inverse (it is base-to-camera)", invert_rigid(camera_pose)),
        ("the camera's body frame turned to its optical frame (it is the pose of ROS's "
         "camera_link, x forward)", camera_pose @ LINK_FROM_OPTICAL),
        ("its inverse turned to the optical frame (it is base-to-camera_link)",
         invert_rigid(camera_pose) @ LINK_FROM_OPTICAL),
        ("the OpenGL camera axes turned to OpenCV's (it is the pose of a camera with y up and "
         "z backward, as Blender, NeRF and Open3D's viewer write it)", camera_pose @ GL_FROM_CV),
        ("its quaternion read in w, x, y, z order (pose files give x, y, z, w)",
         _quaternion_reordered(camera_pose)),
    )  # fmt: skip
    found: list[tuple[float, str]] = []
    for name, pose in mix_ups:
        try:
            plane = _table_in_base(points, pose, seed)
        except GrasptuneError:
            continue
        tilt = plane.tilt()
        if tilt <= max(within / 2, LEVEL_TILT):  # accepted: within TABLE_MAX_TILT
            found.append((tilt, name))
    return min(found)[1] if found else None


def _table_frame(plane: Plane) -> np.ndarray:
    """(4, 4) the table frame in the input frame: z along the normal, origin on the plane.

    A horizontal plane (normal +z) keeps the input frame's axes and lies at its origin's
    height, so the base frame's table z = h gives the base frame moved up by h."""
    from grasptune.plan.cloud import table_frame

    normal = np.asarray(plane.normal, dtype=float)
    if np.allclose(normal, [0.0, 0.0, 1.0], atol=1e-12):
        pose = np.eye(4)
        pose[2, 3] = float(plane.point[2])
        return pose
    return table_frame(plane)
