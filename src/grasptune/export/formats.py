"""Pure array conversions between grasptune's grasps and three published grasp formats.

grasptune's grasp (``DESIGN.md``): a pose ``T`` (4 × 4) of the grasp frame in the object frame,
origin ``p`` at the centre of the closing region (on the closing line, midway between its two
surface hits; the pads' contacts lie on the pad faces, up to L/2 off that line), columns of the
rotation **x** = approach, **y** = closing axis, **z** = x × y, plus the width ``w`` where the
pads stop (metres). Every function here takes and returns
whole arrays (a single grasp is N = 1), float64 unless a format fixes another dtype; lengths in
metres, angles in radians. Files are written and read in :mod:`grasptune.export.files`.

Layout facts, each with the public file it was read from:

**GraspNet-1Billion** (repository graspnet/graspnetAPI)

* ``graspnetAPI/grasp.py``: a grasp is one row of ``GRASP_ARRAY_LEN = 17`` numbers,
  ``[score, width, height, depth, rotation (3 × 3, row-major, 9), translation (3), object_id]``;
  ``GraspGroup`` holds an (N, 17) array (``loadGrasp`` builds its rows as float32),
  ``save_npy`` writes it with ``np.save`` and ``from_npy`` reads it back with ``np.load``, the
  dtype kept; grasptune writes float32, as ``loadGrasp``'s rows.
* ``graspnetAPI/utils/eval_utils.py`` ``collision_detection``: points go into the gripper frame as
  ``(q − translation) @ R``, so the rotation's columns are the gripper axes in the scene frame:
  column 0 the approach, column 1 the closing (width) direction, column 2 the height direction,
  as grasptune's columns. The fingers occupy approach coordinates ``(−depth_base, depth)`` with
  ``depth_base = 0.02`` and inner faces at ±width/2, the palm plate lies behind
  ``−depth_base``, and the force-closure check builds its dex-net jaw line at
  ``translation + depth · approach`` (``center = [depth, 0, 0]`` in the gripper frame).
  ``graspnetAPI/utils/utils.py`` ``plot_gripper_pro_max`` draws the same model: finger boxes from
  ``−depth_base − finger_width`` to ``depth`` along the approach, so ``depth`` is where the
  fingertips end, ahead of the translation point (the labels' grasp point, ``points`` in
  ``docs/source/grasp_format.rst``).
* ``graspnetAPI/graspnet.py`` ``loadGrasp``: ``score = 1.1 − μ`` and the height column is the
  constant ``GRASP_HEIGHT = 0.02`` (its evaluation reads a fixed 0.02 height and ignores the
  column).

GraspNet's gripper closes its jaw line at the fingertips; grasptune's contacts are at the pad
centre, L/2 behind its tips. The conversion keeps what the score was computed for: GraspNet's
jaw line (``translation + depth · approach``) is grasptune's origin, so for grasps made with
``--contacts centre-line`` GraspNet's own force-closure evaluation closes on grasptune's
contacts (pad contacts lie anywhere on the pad face, up to L/2 off that line). Its width is the
hand's opening, the stored width plus :data:`GRASPNET_WIDTH_CLEARANCE`. ``depth`` is a free
choice; :func:`graspnet_depth` picks the one that puts GraspNet's palm plate
(``translation − depth_base · approach``) on grasptune's palm face. The rows are in the
object's (mesh) frame; a scene's camera frame is ``GraspGroup.transform``'s business.

**ACRONYM** (repository NVlabs/acronym, ``acronym_tools/acronym.py``)

* ``load_grasps``: ``grasps/transforms`` (N, 4, 4) and ``grasps/qualities/flex/object_in_gripper``
  (N,); ``load_mesh``: ``object/file`` (mesh path, joined to a mesh root) and ``object/scale``
  (multiplied into the mesh, ``apply_scale``).
* ``create_gripper_marker`` (the Franka hand): origin at the hand base, a stem along +z from
  z = 0 to 0.066, the finger lines at x = ±0.041 from z = 0.066 to 0.11217: the approach is +z,
  the fingers close along x, and the finger base (palm face) is 0.066 m in front of the hand base.

grasptune → ACRONYM: ``z_A = x``, ``x_A = y``, ``y_A = z_A × x_A = z`` (right-handed, a cyclic
permutation of the columns), origin moved back along the approach by the hand-base offset ``d``
(:func:`hand_base_offset`): ``T_A = T · M(d)`` with ``M(d)`` the fixed pose of the ACRONYM frame in
the grasp frame.

**PointNetGPD** (repository lianghongzhuo/PointNetGPD)

* ``dex-net/apps/generate-dataset-canny.py``: each object's grasps are saved with ``np.save`` as
  an (N, 12) array, one row per grasp: the dex-net ``ParallelJawPtGrasp3D.configuration`` (10
  numbers) followed by ``[score_friction, score_canny]`` (the smallest swept μ at which the grasp
  is force-closed, and its Ferrari-Canny quality at that μ).
* ``graspnetAPI/utils/dexnet/grasping/grasp.py`` (the dex-net copy in graspnet/graspnetAPI, same
  class): the configuration is ``[center (3), axis (3), max width, approach angle, jaw width,
  min width]``; the axis is the line between the jaws; the rotation is
  ``R2 · R_y(angle)`` with ``R2 = [x0, axis, x0 × axis]``, ``x0 = normalise([a_y, −a_x, 0])``
  (``[1, 0, 0]`` when the axis is vertical) and ``R_y`` the rotation about the grasp's y axis;
  column 0 is the approach.
* ``PointNetGPD/model/dataset.py`` (``PointGraspDataset.collect_pc`` and ``__getitem__``): reads
  ``ycb_grasp/<tag>/<object>.npy``, uses columns 0:3 (centre), 3:6 (axis), 6 (width), 7 (angle)
  and the last two (``level_score``, ``refine_score``); ``score = level + 0.01 · refine`` is
  thresholded into good/bad. The network's input points are in the local frame with rows
  ``[approach, binormal, minor_normal]`` and ``minor_normal = binormal × approach``, which is
  **minus** grasptune's z (PointNetGPD's frame is left-handed), origin at the centre, cropped to
  |x| < w/4, |y| < w/2, |z| < w/4 (w the configuration's width) and resampled to a fixed count.

Those are the only facts used; no code was copied.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from grasptune.geometry.rotations import poses_from

#: Numbers per grasp row (graspnetAPI ``grasp.py``).
GRASPNET_ARRAY_LEN = 17
#: Length of GraspNet's gripper behind the translation point to the palm plate, metres
#: (``depth_base`` in graspnetAPI ``utils/eval_utils.py`` and ``utils/utils.py``).
GRASPNET_DEPTH_BASE = 0.02
#: The height graspnetAPI writes in every row (``GRASP_HEIGHT`` in ``graspnet.py``), metres.
GRASPNET_HEIGHT = 0.02
#: Added to the stored width (where the pads stop) for GraspNet's width, metres: GraspNet's
#: width is the hand's opening (its maintainers' reading), and its evaluator's finger boxes
#: start at ±width/2, so an opening equal to that width puts the object's surface in the
#: fingers (5 mm clear on each side; capped at the gripper's maximum opening). The height
#: column is the gripper's pad width, not graspnetAPI's constant :data:`GRASPNET_HEIGHT`.
GRASPNET_WIDTH_CLEARANCE = 0.01
#: Columns of a PointNetGPD grasp row: dex-net configuration (10) + friction level + Canny.
POINTNETGPD_ROW_LEN = 12
#: ACRONYM's Franka hand: palm face (finger base) in front of the hand base, metres
#: (acronym_tools ``create_gripper_marker``: ``6.59999996e-02``).
ACRONYM_FRANKA_PALM_FACE = 0.066


def _check_poses(poses: np.ndarray) -> np.ndarray:
    poses = np.asarray(poses, dtype=float)
    if poses.ndim != 3 or poses.shape[1:] != (4, 4):
        raise ValueError(f"poses must have shape (N, 4, 4), got {poses.shape}")
    return poses


def _column(values, n: int, name: str) -> np.ndarray:
    """A scalar or (N,) argument as an (N,) float64 array."""
    try:
        return np.broadcast_to(np.asarray(values, dtype=float), (n,))
    except ValueError:
        raise ValueError(f"{name} must be a scalar or have shape ({n},)") from None


def nearest_rotations(matrices: np.ndarray) -> np.ndarray:
    """The nearest proper rotations (Frobenius norm) to (N, 3, 3) near-rotations.

    Used on rotations read back from float32 files, whose columns are orthonormal only to about
    1e-7. Returns (N, 3, 3) float64 with det +1.
    """
    u, _, vt = np.linalg.svd(np.asarray(matrices, dtype=float))
    det = np.linalg.det(u @ vt)
    u[:, :, 2] *= det[:, None]  # flip the last axis where u·vt would be a reflection
    return u @ vt


# --- GraspNet ------------------------------------------------------------------------------


class GraspNetGrasps(NamedTuple):
    """GraspNet rows unpacked, all (N, ...) float64.

    Attributes:
        poses: (N, 4, 4) grasptune grasp poses, metres, object frame.
        widths: (N,) opening width, metres.
        scores: (N,) the score column.
        heights: (N,) the height column, metres.
        depths: (N,) the depth column, metres.
        object_ids: (N,) int64 object ids.
    """

    poses: np.ndarray
    widths: np.ndarray
    scores: np.ndarray
    heights: np.ndarray
    depths: np.ndarray
    object_ids: np.ndarray


def graspnet_depth(finger_length: float, pad_length: float) -> float:
    """The GraspNet ``depth`` that puts GraspNet's palm plate on grasptune's palm face, metres.

    With the jaw line at grasptune's origin, GraspNet's palm plate sits ``depth + depth_base``
    behind it; grasptune's palm face sits ``finger_length − pad_length / 2`` behind it (the pads
    are at the fingertips, ``GripperSpec.finger_base_x``). Franka: 0.0463 − 0.0089 − 0.02 =
    0.0174 m; Robotiq 2F-85: 0.045 − 0.01875 − 0.02 = 0.00625 m. Never negative (a gripper with
    fingers shorter than GraspNet's 2 cm base gets depth 0).

    Args:
        finger_length: palm face to fingertip, metres (``GripperSpec.finger_length``).
        pad_length: pad extent along the approach, metres (``GripperSpec.pad_length``).
    """
    return max(finger_length - pad_length / 2 - GRASPNET_DEPTH_BASE, 0.0)


def graspnet_opening(widths: np.ndarray, max_opening: float) -> np.ndarray:
    """GraspNet's width of grasps whose contacts are ``widths`` (N,) apart: the contact
    distance plus :data:`GRASPNET_WIDTH_CLEARANCE`, at most ``max_opening``, metres (N,)."""
    return np.minimum(np.asarray(widths, dtype=float) + GRASPNET_WIDTH_CLEARANCE, max_opening)


def to_graspnet(
    poses: np.ndarray,
    widths: np.ndarray,
    scores: np.ndarray,
    *,
    depth: float | np.ndarray,
    height: float | np.ndarray = GRASPNET_HEIGHT,
    object_id: int | np.ndarray = 0,
) -> np.ndarray:
    """grasptune grasps → GraspNet ``GraspGroup`` rows.

    Args:
        poses: (N, 4, 4) grasp poses, metres, object frame (origin at the pad centre).
        widths: (N,) GraspNet's width, the hand's opening, metres (:func:`graspnet_opening`
            of the stored width).
        scores: (N,) quality, any scale; GraspNet's score column.
        depth: scalar or (N,) metres: how far ahead of the translation GraspNet's jaw line and
            fingertips are (:func:`graspnet_depth`).
        height: scalar or (N,) metres, gripper extent along the grasp z.
        object_id: scalar or (N,) int, GraspNet object index.

    Returns:
        (N, 17) float64 rows ``[score, width, height, depth, R (9), translation (3), object_id]``
        with ``translation = p − depth · approach``; cast to float32 to write GraspNet's dtype.
    """
    poses = _check_poses(poses)
    n = len(poses)
    rows = np.empty((n, GRASPNET_ARRAY_LEN))
    depths = _column(depth, n, "depth")
    rows[:, 0] = _column(scores, n, "scores")
    rows[:, 1] = _column(widths, n, "widths")
    rows[:, 2] = _column(height, n, "height")
    rows[:, 3] = depths
    rows[:, 4:13] = poses[:, :3, :3].reshape(n, 9)
    rows[:, 13:16] = poses[:, :3, 3] - depths[:, None] * poses[:, :3, 0]
    rows[:, 16] = _column(object_id, n, "object_id")
    return rows


def from_graspnet(rows: np.ndarray) -> GraspNetGrasps:
    """GraspNet rows (N, 17) → grasptune poses and the other columns (inverse of to_graspnet).

    The rotation is projected onto the nearest rotation (float32 files hold it to ~1e-7), then
    the origin is ``translation + depth · approach``.
    """
    rows = np.asarray(rows, dtype=float)
    if rows.ndim != 2 or rows.shape[1] != GRASPNET_ARRAY_LEN:
        raise ValueError(f"GraspNet rows must have shape (N, 17), got {rows.shape}")
    n = len(rows)
    rotations = rows[:, 4:13].reshape(n, 3, 3)
    if n:
        rotations = nearest_rotations(rotations)
    depths = rows[:, 3]
    origins = rows[:, 13:16] + depths[:, None] * rotations[:, :, 0]
    return GraspNetGrasps(
        poses=poses_from(rotations, origins),
        widths=rows[:, 1].copy(),
        scores=rows[:, 0].copy(),
        heights=rows[:, 2].copy(),
        depths=depths.copy(),
        object_ids=np.rint(rows[:, 16]).astype(np.int64),
    )


# --- ACRONYM -------------------------------------------------------------------------------

#: Pose of the ACRONYM gripper frame's axes in the grasp frame: x_A = y, y_A = z, z_A = x.
_ACRONYM_AXES = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def acronym_frame(base_offset: float) -> np.ndarray:
    """(4, 4) pose of the ACRONYM gripper frame in the grasp frame.

    Args:
        base_offset: distance from the hand base to the grasp origin along the approach, metres.
    """
    m = np.eye(4)
    m[:3, :3] = _ACRONYM_AXES
    m[0, 3] = -base_offset
    return m


def hand_base_offset(
    name: str, finger_length: float, pad_length: float, palm_depth: float
) -> float:
    """Hand base → grasp origin along the approach for ACRONYM/GraspGen frames, metres.

    The grasp origin is ``finger_length − pad_length / 2`` in front of the palm face
    (``GripperSpec.finger_base_x``). Behind the palm face, the hand base is taken as the back
    of the spec's palm box, ``palm_depth`` (the only base a spec describes), except for the
    built-in ``franka``: its palm box is a conservative 0.092 m collision hull that reaches 26 mm
    behind the flange, while ACRONYM's Franka hand base is the flange, 0.066 m behind the palm
    face (``ACRONYM_FRANKA_PALM_FACE``). So Franka gets 0.066 + 0.0463 − 0.0089 = 0.1034 m, which
    is franka_description's ``panda_hand_tcp`` and puts grasptune's pads on ACRONYM's finger lines
    (grasptune's fingertip, 0.1123, is 0.13 mm beyond ACRONYM's 0.11217). The Robotiq 2F-85
    gives 0.116 + 0.045 − 0.01875 = 0.14225 m from the back of its coupling.

    Args:
        name: gripper name (``GripperSpec.name``).
        finger_length, pad_length, palm_depth: the spec's fields, metres.
    """
    behind_palm = ACRONYM_FRANKA_PALM_FACE if name == "franka" else palm_depth
    return finger_length - pad_length / 2 + behind_palm


def to_acronym(poses: np.ndarray, base_offset: float) -> np.ndarray:
    """grasptune poses → ACRONYM ``grasps/transforms``.

    Args:
        poses: (N, 4, 4) grasp poses, metres, object frame.
        base_offset: hand base → grasp origin along the approach, metres (:func:`hand_base_offset`).

    Returns:
        (N, 4, 4) float64 poses of the ACRONYM gripper frame (origin at the hand base, z the
        approach, x the closing axis) in the object frame.
    """
    return _check_poses(poses) @ acronym_frame(base_offset)


def from_acronym(transforms: np.ndarray, base_offset: float) -> np.ndarray:
    """ACRONYM transforms (N, 4, 4) → grasptune poses (N, 4, 4), metres (inverse of to_acronym)."""
    return _check_poses(transforms) @ np.linalg.inv(acronym_frame(base_offset))


# --- PointNetGPD ---------------------------------------------------------------------------


def _dexnet_base_axes(axes: np.ndarray) -> np.ndarray:
    """dex-net's unrotated frame ``[x0, axis, x0 × axis]``: (N, 3) unit axes → (N, 3, 3)."""
    x0 = np.stack([axes[:, 1], -axes[:, 0], np.zeros(len(axes))], axis=1)
    norm = np.linalg.norm(x0, axis=1)
    vertical = norm == 0
    x0[vertical] = (1.0, 0.0, 0.0)
    norm[vertical] = 1.0
    x0 /= norm[:, None]
    return np.stack([x0, axes, np.cross(x0, axes)], axis=2)


def to_pointnetgpd(
    poses: np.ndarray,
    open_width: float,
    level_score: np.ndarray,
    refine_score: float | np.ndarray = 0.0,
) -> np.ndarray:
    """grasptune poses → PointNetGPD grasp rows (dex-net configuration + the two scores).

    Args:
        poses: (N, 4, 4) grasp poses, metres, object frame.
        open_width: the gripper's opening, metres: dex-net's configuration width, which
            PointNetGPD's loader uses to size its crop box (the per-grasp contact distance is
            not part of the row).
        level_score: (N,) the friction level μ of PointNetGPD's sweep.
        refine_score: scalar or (N,) tie-break quality (dex-net's Ferrari-Canny slot).

    Returns:
        (N, 12) float64 rows ``[center (3), axis (3), open_width, approach_angle (rad),
        jaw_width 0, min_width 0, level_score, refine_score]``.
    """
    poses = _check_poses(poses)
    n = len(poses)
    approach = poses[:, :3, 0]
    axes = poses[:, :3, 1]
    base = _dexnet_base_axes(axes)
    # approach = R2 · R_y(angle) · e_x = cos(angle) · x0 + sin(angle) · (x0 × axis)
    angle = np.arctan2(
        np.einsum("ni,ni->n", approach, base[:, :, 2]),
        np.einsum("ni,ni->n", approach, base[:, :, 0]),
    )
    rows = np.zeros((n, POINTNETGPD_ROW_LEN))
    rows[:, 0:3] = poses[:, :3, 3]
    rows[:, 3:6] = axes
    rows[:, 6] = open_width
    rows[:, 7] = angle
    rows[:, 10] = _column(level_score, n, "level_score")
    rows[:, 11] = _column(refine_score, n, "refine_score")
    return rows


def from_pointnetgpd(rows: np.ndarray) -> np.ndarray:
    """PointNetGPD grasp rows (N, 12) → grasptune poses (N, 4, 4) (inverse of to_pointnetgpd)."""
    rows = np.asarray(rows, dtype=float)
    if rows.ndim != 2 or rows.shape[1] != POINTNETGPD_ROW_LEN:
        raise ValueError(f"PointNetGPD rows must have shape (N, 12), got {rows.shape}")
    axes = rows[:, 3:6] / np.linalg.norm(rows[:, 3:6], axis=1, keepdims=True)
    base = _dexnet_base_axes(axes)
    c, s = np.cos(rows[:, 7]), np.sin(rows[:, 7])
    approach = c[:, None] * base[:, :, 0] + s[:, None] * base[:, :, 2]
    rotations = np.stack([approach, axes, np.cross(approach, axes)], axis=2)
    return poses_from(rotations, rows[:, 0:3])


def to_pointnetgpd_points(points: np.ndarray) -> np.ndarray:
    """Closing-region points, grasp frame → PointNetGPD's local frame (z negated).

    Args:
        points: (N, P, 3) metres in the grasp frame (approach, closing, x × y).

    Returns:
        (N, P, 3) same dtype, in ``[approach, binormal, binormal × approach]``.
    """
    out = np.array(points, copy=True)
    out[..., 2] *= -1
    return out


def from_pointnetgpd_points(points: np.ndarray) -> np.ndarray:
    """PointNetGPD's local frame → grasp frame (the same z flip; its own inverse)."""
    return to_pointnetgpd_points(points)
