"""The export stage: a grasptune dataset → a GraspNet, ACRONYM or PointNetGPD file.

Scores (``scores``):

* ``auto``: the simulation's rescored quality when the dataset holds a simulation result (the
  newest, or the one named by ``sim``), otherwise force closure;
* ``force-closure``: only the static annotation;
* ``sim``: the simulation's results (an error when there are none).

With simulation scores, every format holds only the simulated grasps: those past ``simulate
--limit`` have no outcome and are left out (a note says how many; ``--scores force-closure``
exports every grasp), so no format mistakes an untested grasp for a failure.

Per format:

* **GraspNet** score column: the simulation's ``score`` (0 for failed grasps), or GraspNet's
  force-closure score ``1.1 − μ`` as the dataset stores it
  (``scores/force_closure/graspnet_score``: μ the smallest of GraspNet's sweep 0.2 … 1.2 at which
  the grasp is force-closed); grasps force-closed at none of the sweep are left out of a
  force-closure export, as graspnetAPI's ``loadGrasp`` leaves them out (a score for them would
  rank them among GraspNet's). Width = the hand's opening
  (:func:`~grasptune.export.formats.graspnet_opening`: the stored width plus 10 mm);
  height = the pad width; depth from :func:`~grasptune.export.formats.graspnet_depth`; object
  id = ``object_id``.
* **ACRONYM** ``grasps/qualities/flex/object_in_gripper``: whether the simulated trial held (the
  four ``object_motion_during_*`` arrays are the simulation's close shift and rotation and the
  slip and its rotation during the move, metres and radians; ``grasptune/index`` maps each row
  to its grasp in the dataset); without
  a simulation, 1 where the minimal friction is below 1.2 (PointNetGPD's "bad" threshold, as
  :mod:`grasptune.learn.labels` uses it), and no motion arrays. The group's attributes say
  which: these numbers come from MuJoCo or force closure, not from NVIDIA FleX; the key names
  are ACRONYM's so that its tools read them. ``grasps/qualities/grasptune/`` holds the static
  scores (and the simulation's score and failure codes). ``object/file`` and ``object/scale``
  are the mesh file and the scale ``load_mesh`` applies; for an object read from a URDF they
  are its mesh and its (uniform) scale, and the transforms, ``object/com``, ``object/inertia``
  and ``grasptune/contacts`` are in that mesh's frame (the URDF's ``<origin>`` taken out;
  ``grasptune/`` attribute ``mesh_to_object``). The Franka hand's
  ``gripper/type`` is ACRONYM's name for it, ``panda``.
* **PointNetGPD** friction level (``grasps[:, 10]``): the PointNetGPD sweep label; grasps not
  force-closed at μ = 2.0 are left out, as PointNetGPD's generator never writes them; with a
  simulation, a grasp whose trial lost the object (:data:`grasptune.learn.labels.LOST_FAILURES`)
  gets the sweep's worst level 2.0 (bad in both of PointNetGPD's class splits), the rule
  grasptune's own training uses; the others keep their level.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from grasptune import __version__, defaults
from grasptune.constants import MAX_LABELLED_FRICTION
from grasptune.errors import GrasptuneError
from grasptune.export import files, formats
from grasptune.learn.labels import BAD, BAD_FRICTION, friction_classes, lost_object

FORMATS = ("graspnet", "acronym", "pointnetgpd")
SCORE_SOURCES = ("auto", "force-closure", "sim")
SUFFIXES = {"graspnet": ".npy", "acronym": ".h5", "pointnetgpd": ".npz"}
#: GraspNet stores the object id as a float32; ids above 2**24 would not survive.
MAX_OBJECT_ID = 2**24


@dataclass(frozen=True)
class ExportResult:
    """What :func:`export_dataset` wrote."""

    out: Path
    format: str
    num_grasps: int
    score_source: str
    """``force-closure`` or ``sim:<protocol>``."""
    notes: tuple[str, ...]


def export_dataset(
    dataset: str | Path,
    out: str | Path,
    fmt: str,
    *,
    scores: str = defaults.EXPORT_SCORES,
    sim: str | None = None,
    object_id: int | None = None,
    base_offset: float | None = None,
    overwrite: bool = False,
) -> ExportResult:
    """Convert one dataset file to ``fmt`` and write it to ``out`` atomically, with ``out``
    locked meanwhile (:func:`grasptune.locking.exclusive`; arguments: :func:`_export`)."""
    from grasptune.locking import exclusive

    with exclusive(Path(out), "grasptune export"):
        return _export(
            dataset,
            out,
            fmt,
            scores=scores,
            sim=sim,
            object_id=object_id,
            base_offset=base_offset,
            overwrite=overwrite,
        )


def _export(
    dataset: str | Path,
    out: str | Path,
    fmt: str,
    *,
    scores: str,
    sim: str | None,
    object_id: int | None,
    base_offset: float | None,
    overwrite: bool,
) -> ExportResult:
    """Convert one dataset file to ``fmt`` and write it to ``out`` atomically.

    Args:
        dataset: a grasptune dataset (.h5).
        out: the file to write; its suffix must be the format's (.npy, .h5, .npz).
        fmt: ``graspnet``, ``acronym`` or ``pointnetgpd``.
        scores: ``auto``, ``force-closure`` or ``sim`` (module docstring).
        sim: name of the simulation result to use (default: the newest).
        object_id: GraspNet only: its object id column (None: ``defaults.GRASPNET_OBJECT_ID``, 0).
        base_offset: ACRONYM only: hand base → grasp origin, metres (default from the gripper,
            :func:`~grasptune.export.formats.hand_base_offset`).
        overwrite: replace an existing ``out``.
    """
    from grasptune.io.dataset import read_grasps, read_gripper, read_sim, sim_groups
    from grasptune.io.paths import check_output_path

    dataset, out = Path(dataset), Path(out)
    _check_options(fmt, scores, sim, object_id, base_offset, out)
    identity = _file_identity(dataset)
    grasps, regions = read_grasps(dataset)  # checks that the dataset is one
    if out.exists() and out.resolve() == dataset.resolve():
        raise GrasptuneError(f"--out {out} is the dataset itself; give another file name")
    check_output_path(out, overwrite)
    gripper = read_gripper(dataset)
    stored = _stored_arrays(dataset)

    names = sim_groups(dataset)
    source = scores if scores != "auto" else ("sim" if names or sim else "force-closure")
    result = None
    if source == "sim":
        if not names:
            raise GrasptuneError(
                f"{dataset} holds no simulation results; run grasptune simulate first, "
                "or export with --scores force-closure"
            )
        result = read_sim(dataset, sim)
    if _file_identity(dataset) != identity:  # its parts would come from two files
        raise GrasptuneError(
            f"{dataset} was replaced while it was read (a generate or simulate writing it); "
            "export again when that has finished"
        )
    label = f"sim:{result['name']}" if result else "force-closure"
    notes: list[str] = []
    simulated = np.ones(len(grasps), dtype=bool)
    if result is not None:
        simulated = result["simulated"]
        if not simulated.all():
            notes.append(
                f"{int((~simulated).sum())} grasp(s) were not simulated (past simulate --limit) "
                "and are left out; --scores force-closure exports every grasp"
            )

    if fmt == "graspnet":
        if result is not None:
            keep = np.flatnonzero(simulated)
            score = result["score"][keep]
        else:
            keep = np.flatnonzero(stored["graspnet_force_closed"])
            score = stored["graspnet_score"][keep]
            if len(keep) < len(grasps):
                notes.append(
                    f"{len(grasps) - len(keep)} grasp(s) not force-closed at mu = 1.2 left out "
                    "(GraspNet's loadGrasp leaves them out)"
                )
        depth = formats.graspnet_depth(gripper.finger_length, gripper.pad_length)
        rows = formats.to_graspnet(
            grasps.poses[keep],
            formats.graspnet_opening(grasps.widths[keep], gripper.max_opening),
            score,
            depth=depth,
            height=gripper.pad_width,
            object_id=defaults.GRASPNET_OBJECT_ID if object_id is None else object_id,
        )
        files.write_graspnet(out, rows)
        count = len(rows)
    elif fmt == "acronym":
        offset = (
            base_offset
            if base_offset is not None
            else formats.hand_base_offset(
                gripper.name, gripper.finger_length, gripper.pad_length, gripper.palm_depth
            )
        )
        index = np.flatnonzero(simulated)
        _write_acronym(out, dataset, grasps, gripper, stored, result, offset, index)
        notes.append(f"hand base {offset * 1000:.1f} mm behind the grasp point")
        count = len(index)
    else:
        count, dropped = _write_pointnetgpd(
            out, dataset, grasps, regions, gripper, stored, result, simulated
        )
        if dropped:
            notes.append(
                f"{dropped} grasp(s) not force-closed at mu = 2.0 left out "
                "(PointNetGPD's generator never writes them)"
            )
    return ExportResult(out, fmt, count, label, tuple(notes))


def _check_options(fmt, scores, sim, object_id, base_offset, out: Path) -> None:
    if fmt not in FORMATS:
        raise GrasptuneError(f"unknown format {fmt!r}; use one of: {', '.join(FORMATS)}")
    if scores not in SCORE_SOURCES:
        raise GrasptuneError(f"--scores must be one of {', '.join(SCORE_SOURCES)}, got {scores!r}")
    if sim is not None and scores == "force-closure":
        raise GrasptuneError(
            "--sim picks simulation results; it cannot go with --scores force-closure"
        )
    suffix = SUFFIXES[fmt]
    if out.suffix.lower() != suffix:
        raise GrasptuneError(
            f"--format {fmt} writes a {suffix} file; give --out a name ending in {suffix} "
            f"(got {out.name})"
        )
    if object_id is not None:
        if fmt != "graspnet":
            raise GrasptuneError("--object-id applies to --format graspnet only")
        if isinstance(object_id, bool) or not 0 <= int(object_id) < MAX_OBJECT_ID:
            raise GrasptuneError(f"--object-id must be in [0, {MAX_OBJECT_ID}), got {object_id}")
    if base_offset is not None:
        if fmt != "acronym":
            raise GrasptuneError("--base-offset applies to --format acronym only")
        if not (math.isfinite(base_offset) and 0 <= base_offset <= 1.0):
            raise GrasptuneError(
                f"--base-offset must be between 0 and 1000 mm, got {base_offset * 1000:g} mm"
            )


def _decode(value):
    if isinstance(value, bytes):
        return value.decode()
    if isinstance(value, np.generic):
        return value.item()
    return value


def _stored_arrays(dataset: Path) -> dict[str, Any]:
    """What the readers of :mod:`grasptune.io.dataset` do not return: /object attributes and the
    stored sweep labels (the file was already checked by ``read_grasps``)."""
    from grasptune.constants import GRASPNET_FRICTION_SWEEP
    from grasptune.geometry.force_closure import graspnet_score, sweep_labels
    from grasptune.io.dataset import open_dataset

    with open_dataset(dataset) as f:
        fc = f["scores/force_closure"]
        mu = fc["min_friction"][()]
        out = {
            "object": {k: _decode(v) for k, v in f["object"].attrs.items()},
            "pointnetgpd": fc["pointnetgpd"][()],
            "asymmetry_weight": f["scores/asymmetry/weight"][()],
        }
        labels = sweep_labels(mu, GRASPNET_FRICTION_SWEEP)
        out["graspnet_force_closed"] = labels > 0
        # derived, not read: files written before the unlabelled score was -1 hold 0 there
        out["graspnet_score"] = graspnet_score(labels)
    return out


#: ACRONYM's names of grasptune's built-in grippers (its dataset's ``gripper/type``).
ACRONYM_GRIPPER_TYPES = {"franka": "panda"}


def _file_identity(path: Path) -> tuple | None:
    """What changes when a file is rewritten or replaced (every grasptune writer renames a new
    file over the old one): its device, inode, size and modification time; None if absent."""
    try:
        info = os.stat(path)
    except OSError:
        return None
    return info.st_dev, info.st_ino, info.st_size, info.st_mtime_ns


def _acronym_mesh(obj_attrs: dict) -> tuple[str, float, np.ndarray]:
    """The mesh file ACRONYM's ``load_mesh`` should read, the scale it applies, and (4, 4) the
    pose of that scaled mesh's frame in the object frame (identity unless from a URDF)."""
    source, unit_scale = str(obj_attrs.get("source", "")), float(obj_attrs.get("unit_scale", 1.0))
    if Path(source).suffix.lower() != ".urdf":
        return source, unit_scale, np.eye(4)
    from grasptune.io.urdf import read_urdf

    if not Path(source).is_file():
        raise GrasptuneError(
            f"the object was read from {source}, which is gone: the ACRONYM export names the "
            "URDF's mesh file and scale, so it needs the URDF"
        )
    urdf = read_urdf(source)
    scale = np.asarray(urdf.scale, dtype=float)
    if not np.allclose(scale, scale[0], rtol=1e-9):
        raise GrasptuneError(
            f"{source} scales its mesh by {scale.tolist()} (not uniformly); ACRONYM's "
            "object/scale is one number"
        )
    # object = unit_scale * origin * scale * mesh: a rigid pose of the mesh scaled by
    # unit_scale * scale.
    mesh_to_object = np.asarray(urdf.origin, dtype=float).copy()
    mesh_to_object[:3, 3] *= unit_scale
    return str(urdf.mesh_path), float(unit_scale * scale[0]), mesh_to_object


def _write_acronym(out, dataset, grasps, gripper, stored, result, offset, index) -> None:
    """Write the grasps at ``index`` (those with an outcome) as an ACRONYM file."""
    from grasptune.sensing.camera import invert_rigid

    grasps = grasps.take(index)

    obj_attrs = stored["object"]
    mesh_file, mesh_scale, mesh_to_object = _acronym_mesh(obj_attrs)
    obj: dict[str, Any] = {
        "file": mesh_file,
        "scale": mesh_scale,
        "volume": float(obj_attrs.get("volume", np.nan)),
        "com": np.asarray(obj_attrs.get("com", np.full(3, np.nan)), dtype=float),
    }
    ours: dict[str, np.ndarray] = {
        "min_friction": grasps.min_friction,
        "graspnet_score": stored["graspnet_score"][index],
        "asymmetry_weight": stored["asymmetry_weight"][index],
        "index": index.astype(np.int64),
    }
    if result is not None:
        flex = {
            "object_in_gripper": result["held"][index].astype(np.int64),
            "object_motion_during_closing_linear": result["close_shift"][index],
            "object_motion_during_closing_angular": result["close_rotation"][index],
            "object_motion_during_shaking_linear": result["slip"][index],
            "object_motion_during_shaking_angular": result["slip_rotation"][index],
        }
        flex_attrs = {
            "source": f"grasptune simulate, protocol '{result['name']}' (MuJoCo, not NVIDIA "
            "FleX; the key names are ACRONYM's so that its tools read them)",
            "units": "linear: metres, angular: radians",
            "shaking": "the simulation's move phase (lift and turn): slip and slip rotation "
            "of the object relative to the hand",
        }
        attrs = result["attrs"]
        for key in ("mass", "density", "friction"):
            if attrs.get(key) is not None:
                obj[key] = float(attrs[key])
        if attrs.get("com") is not None:
            obj["com"] = np.asarray(attrs["com"], dtype=float)
        if attrs.get("inertia") is not None:
            obj["inertia"] = np.asarray(attrs["inertia"], dtype=float)
        ours["sim_score"] = result["score"][index]
        ours["sim_failure"] = result["failure"][index]
    else:
        mu = grasps.min_friction
        # PointNetGPD's bad class (grasptune's own labels) is the proxy's failure
        flex = {"object_in_gripper": (friction_classes(mu) != BAD).astype(np.int64)}
        flex_attrs = {
            "source": "grasptune force closure, no simulation (not NVIDIA FleX): 1 where the "
            f"minimal friction coefficient is below {BAD_FRICTION} (PointNetGPD's bad "
            "threshold); the key name is ACRONYM's so that its tools read it",
        }
    # Everything in the frame of the mesh ACRONYM's load_mesh reads (a URDF's <origin> out).
    object_to_mesh = invert_rigid(mesh_to_object)
    rotation, shift = object_to_mesh[:3, :3], object_to_mesh[:3, 3]
    obj["com"] = rotation @ obj["com"] + shift
    if "inertia" in obj:
        obj["inertia"] = rotation @ obj["inertia"] @ rotation.T
    contacts = grasps.contacts @ rotation.T + shift
    files.write_acronym(
        out,
        formats.to_acronym(object_to_mesh @ grasps.poses, offset),
        qualities={"flex": flex, "grasptune": ours},
        quality_attrs={
            "flex": flex_attrs,
            "grasptune": {
                "min_friction": "smallest mu at which the grasp is force-closed",
                "index": "each row's grasp in the dataset (a simulation-scored export holds "
                "only the simulated grasps)",
            },
        },
        obj=obj,
        gripper_type=ACRONYM_GRIPPER_TYPES.get(gripper.name, gripper.name),
        gripper_configuration=np.array([gripper.max_opening / 2]),
        extras={"widths": grasps.widths, "contacts": contacts},
        extra_attrs={
            "base_offset": float(offset),
            "mesh_to_object": mesh_to_object.tolist(),
            "frame": "ACRONYM gripper frame: origin at the hand base, z approach, x closing "
            "axis, y = z x x; grasp origin at base_offset metres along +z",
            "gripper_configuration": "each finger's opening from the centre line, metres "
            "(half the maximum opening)",
            "dataset": str(dataset),
            "scores": "sim:" + result["name"] if result else "force-closure",
            "gripper_spec": gripper.to_dict(),
            "object_name": str(obj_attrs.get("name", "")),
            "object_sha256": str(obj_attrs.get("sha256", "")),
            "code_version": __version__,
        },
    )


def _write_pointnetgpd(
    out, dataset, grasps, regions, gripper, stored, result, simulated
) -> tuple[int, int]:
    """Write the simulated (``simulated``: (N,) bool) grasps force-closed at μ = 2.0 as a
    PointNetGPD file; returns (written, left out as not force-closed)."""
    level = np.asarray(stored["pointnetgpd"], dtype=float)
    closed = level > 0
    keep = closed & simulated
    if result is not None:
        level = np.where(lost_object(result["failure"]), MAX_LABELLED_FRICTION, level)
    index = np.flatnonzero(keep)
    rows = formats.to_pointnetgpd(grasps.poses[index], gripper.max_opening, level[index], 0.0)
    arrays: dict[str, np.ndarray] = {
        "grasps": rows,
        "points": formats.to_pointnetgpd_points(regions.points[index]).astype(np.float32),
        "counts": regions.counts[index],
        "widths": grasps.widths[index],
        "min_friction": grasps.min_friction[index],
        "index": index.astype(np.int64),
    }
    if result is not None:
        arrays["sim_held"] = result["held"][index]
        arrays["sim_score"] = result["score"][index]
        arrays["sim_failure"] = result["failure"][index]
    meta = {
        "format": "pointnetgpd",
        "grasps_columns": "center(3) axis(3) open_width approach_angle jaw_width min_width "
        "level_score refine_score",
        "level_score": "PointNetGPD sweep label (smallest of 0.4 ... 2.0 at which the grasp is "
        "force-closed)" + ("; 2.0 where the simulated trial lost the object" if result else ""),
        "refine_score": "0: no Ferrari-Canny quality (PointNetGPD adds it x 0.01 as a tie-break)",
        "points_frame": "rows approach, binormal, binormal x approach (PointNetGPD's local "
        "frame: grasptune's z negated), metres, origin at the grasp point",
        "closing_region": "grasptune's: the gripper's pad box, not PointNetGPD's w/4 crop",
        "dataset": str(dataset),
        "object": str(stored["object"].get("name", "")),
        "gripper": gripper.name,
        "scores": "sim:" + result["name"] if result else "force-closure",
        "code_version": __version__,
    }
    arrays["meta"] = np.array(json.dumps(meta))
    files.write_pointnetgpd(out, arrays)
    return len(index), int((simulated & ~closed).sum())


def read_exported_grasps(path: str | Path, fmt: str) -> tuple[np.ndarray, np.ndarray]:
    """The grasptune poses (N, 4, 4) and widths (N,) of an exported file (round trips).

    An export may hold a subset of the dataset's grasps (PointNetGPD's those force-closed at
    μ = 2.0, every format's the simulated ones under simulation scores); the PointNetGPD and
    ACRONYM files name each row's grasp (``index``, ``grasps/qualities/grasptune/index``).
    """
    if fmt == "graspnet":
        unpacked = formats.from_graspnet(files.read_graspnet(path))
        return unpacked.poses, unpacked.widths
    if fmt == "acronym":
        data = files.read_acronym(path)
        attrs = data["grasptune_attrs"]
        offset = float(attrs["base_offset"])
        stored = attrs.get("mesh_to_object", np.eye(4).tolist())
        mesh_to_object = np.asarray(json.loads(stored) if isinstance(stored, str) else stored)
        poses = mesh_to_object @ formats.from_acronym(data["transforms"], offset)
        return poses, data["grasptune"]["widths"]
    if fmt == "pointnetgpd":
        arrays = files.read_pointnetgpd(path)
        return formats.from_pointnetgpd(arrays["grasps"]), arrays["widths"]
    raise GrasptuneError(f"unknown format {fmt!r}; use one of: {', '.join(FORMATS)}")
