"""The reconstruction's files: the mesh (OBJ, PLY, STL or OFF) and a sidecar JSON beside it.

``drill.obj`` gets ``drill.reconstruction.json``, which records the units (metres), the frame (the
capture's world frame: ``world_from_mesh`` is the identity; ``world_from_table`` is the table
frame used for fusion; ``object_to_world`` is copied from a synthetic capture, so the true mesh
can be brought into the same frame), the table plane, the fusion config, what clean-up did,
timings, ``grasp_generation.max_friction``: the friction limit to generate grasps with on this
mesh (see :data:`RECOMMENDED_MAX_FRICTION`), and ``observation``: the ``drill.observed.npz`` beside
it, the depth points the surface was measured from (:mod:`grasptune.reconstruct.observed`), with
which ``grasptune generate`` keeps fingers off surface no camera saw. The files are written to
temporary names and renamed when complete, the sidecar last.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from grasptune.errors import GrasptuneError
from grasptune.io.hashing import file_sha256
from grasptune.reconstruct.capture import Capture, read_capture
from grasptune.reconstruct.fusion import OBSERVATION_CELL, FusionConfig, Reconstruction, fuse
from grasptune.reconstruct.observed import (
    OBSERVED_RADIUS,
    observed_path,
    sidecar_path,
    write_observation,
)

MESH_SUFFIXES = (".obj", ".ply", ".stl", ".off")
#: What the sidecar's ``observation`` entry copies from the observation file's metadata.
SIDECAR_OBSERVATION_KEYS = (
    "cell_m",
    "radius_m",
    "normal_radius_m",
    "max_normal_angle_deg",
    "mesh_sha256",
)

#: Friction limit recommended for grasps generated on a reconstruction, instead of generation's
#: μ = 2. The face normals of a fused mesh differ from the object's by a few degrees, and near
#: μ = 2 one degree is Δμ ≈ 0.09 (dμ/dα = 1 + μ²), so grasps that need almost μ = 2 on the
#: reconstruction are the likeliest to fail on the object (``benchmarks/RESULTS.md``,
#: "Reconstruction"). ``grasptune generate`` reads it from the sidecar.
RECOMMENDED_MAX_FRICTION = 1.6


@dataclass(frozen=True)
class ReconstructResult:
    """What ``reconstruct`` wrote and found."""

    out: Path
    sidecar: Path
    faces: int
    watertight: bool
    volume: float
    extents: np.ndarray
    frames: int
    notes: tuple[str, ...]
    timings: dict


def _sidecar(
    rec: Reconstruction, capture: Capture, config: FusionConfig, mesh, observation: dict
) -> dict:
    from grasptune import __version__

    return {
        "format": "grasptune-reconstruction",
        "version": 1,
        "units": "m",
        "frame": "the capture's world frame",
        "world_from_mesh": np.eye(4).tolist(),
        "world_from_table": rec.world_from_table.tolist(),
        "object_to_world": capture.scene.get("object_to_world"),
        "table": {"point": rec.table.point.tolist(), "normal": rec.table.normal.tolist()},
        "fused_box_table_frame": rec.volume_bounds.tolist(),
        "capture": str(capture.source),
        "capture_layout": capture.layout,
        "frames": rec.frames,
        "frames_left_out": list(rec.frames_left_out),
        "config": config.to_dict(),
        "mesh": {
            "vertices": len(mesh.vertices),
            "faces": len(mesh.faces),
            "watertight": bool(mesh.is_watertight),
            "volume_m3": float(mesh.volume),
            "extents_m": mesh.extents.tolist(),
        },
        "notes": list(rec.notes),
        "timings_s": rec.timings,
        "grasp_generation": {
            "max_friction": RECOMMENDED_MAX_FRICTION,
            "why": "reconstructed normals are a few degrees off; grasps needing more friction "
            "than this often fail on the real object",
        },
        "observation": observation,
        "code_version": __version__,
    }


def write_reconstruction(
    rec: Reconstruction, capture: Capture, config: FusionConfig, out: Path
) -> Path:
    """Write the mesh, its observation file and its sidecar atomically; returns the sidecar's
    path."""
    mesh = rec.mesh()
    side = sidecar_path(out)
    observed = observed_path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp_mesh = out.with_name(f".{out.stem}.tmp{out.suffix}")
    tmp_side = side.with_name(f".{side.name}.tmp")
    tmp_observed = observed.with_name(f".{observed.name}.tmp")
    try:
        mesh.export(tmp_mesh)
        meta = write_observation(
            tmp_observed,
            rec.observations,
            rec.observation_normals,
            rec.vertex_observation,
            file_sha256(tmp_mesh),
            OBSERVATION_CELL,
        )
        share = float(np.mean(rec.vertex_observation <= OBSERVED_RADIUS))
        observation = {
            "file": observed.name,
            "points": len(rec.observations),
            "observed_vertex_share": share,
            **{k: meta[k] for k in SIDECAR_OBSERVATION_KEYS},
        }
        data = _sidecar(rec, capture, config, mesh, observation)
        tmp_side.write_text(json.dumps(data, indent=1))
        os.replace(tmp_mesh, out)
        os.replace(tmp_observed, observed)
        os.replace(tmp_side, side)
    except BaseException as exc:  # an interrupt too: no temporary file is left behind
        for tmp in (tmp_mesh, tmp_side, tmp_observed):
            tmp.unlink(missing_ok=True)
        if isinstance(exc, OSError):
            raise GrasptuneError(f"cannot write {out}: {exc.strerror or exc}") from None
        raise
    return side


def reconstruct_file(
    capture_path: str | Path,
    out: str | Path,
    config: FusionConfig,
    progress: Callable[[int, int], None] | None = None,
    overwrite: bool = False,
) -> ReconstructResult:
    """Read a capture folder, fuse it and write the mesh and its sidecar (``out`` locked while
    it is made: :func:`grasptune.locking.exclusive`)."""
    from grasptune.io.paths import check_output_path
    from grasptune.locking import exclusive

    start = time.perf_counter()
    out = Path(out)
    if out.suffix.lower() not in MESH_SUFFIXES:
        raise GrasptuneError(
            f"unsupported output format '{out.suffix}' for {out}; use one of: "
            f"{', '.join(MESH_SUFFIXES)}"
        )
    out = check_output_path(out, overwrite)
    capture = read_capture(capture_path)
    with exclusive(out, "grasptune reconstruct"):
        check_output_path(out, overwrite)  # again under the lock
        rec = fuse(capture, config, progress)
        write_start = time.perf_counter()
        side = write_reconstruction(rec, capture, config, out)
    timings = {**rec.timings, "write": time.perf_counter() - write_start}
    timings["total"] = time.perf_counter() - start
    mesh = rec.mesh()
    return ReconstructResult(
        out,
        side,
        len(rec.faces),
        bool(mesh.is_watertight),
        float(mesh.volume),
        mesh.extents,
        rec.frames,
        rec.notes,
        timings,
    )
