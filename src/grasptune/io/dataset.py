"""The HDF5 dataset: one file per object and gripper (layout in ``DESIGN.md``).

```
/                        attrs: schema_version, code_version, created
/object                  attrs: name, source, sha256, unit_scale, watertight, volume, area,
                                com, inertia_unit_density, notes, [mass]
/object/mesh             vertices (V, 3) metres · faces (F, 3): the checked mesh grasps refer to
/gripper                 attrs: name, spec (JSON of every field)
/grasps                  poses (N, 4, 4) · widths (N,) · contacts (N, 2, 3) · normals (N, 2, 3)
                         · visit (N,)          attrs: method, seed, config, funnel, timings,
                                               code_version, contact_model, normal_radius,
                                               pad_depth
/grasps/closing_region   points (N, P, 3) float32, grasp frame · counts (N,)
/scores/force_closure    min_friction (N,) · pointnetgpd (N,) · graspnet (N,) · graspnet_score (N,)
                         attrs: pointnetgpd_sweep, graspnet_sweep, code_version
/scores/asymmetry        weight (N,) · finger_travel (N, 2) metres   attrs: code_version
/scores/sim/<protocol>   held (N,) · failure (N,) · close_shift (N,) · close_rotation (N,)
                         · slip (N,) · slip_rotation (N,) · sim_time (N,) · score (N,)
                         attrs: protocol, failure_reasons, mass, density, friction, com,
                                inertia, decomposition, engine, timings, held_rate, created
```

Schema 2 (this version) stores the contacts where the pads first touch (``contact_model``
``"pads"``, :mod:`grasptune.geometry.pads`) with normals averaged over ``normal_radius`` metres
of surface (:mod:`grasptune.geometry.normals`); ``widths`` is then where the fingers stop and
``min_friction`` is the force closure at those contacts. ``generate --contacts centre-line``
stores Dex-Net's centre-line contacts instead, and ``--normal-radius 0`` the triangles' normals.
Schema 1 files hold centre-line contacts with their triangles' normals and lack the three
attributes; they are read as such (:func:`contact_model`).

``density`` and ``friction`` of the object are chosen by the simulation stage and recorded in its
own group (a refinement of ``DESIGN.md``, which lists them under ``/object``: a stage never
rewrites an earlier stage's group, and two simulations of one file may use different masses);
generation records the geometry they act on (volume, centre of mass, inertia of unit
density) and, when the user gives it (``generate --mass``), the object's real mass in kg: a
property of the object that the later stages read (:func:`object_mass`) unless told otherwise.
Files without it are read as before (mass unknown). Files are written to a temporary name
beside the target and renamed into place once complete, so an interrupted write never leaves a
partial dataset.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from grasptune.constants import GRASPNET_FRICTION_SWEEP, POINTNETGPD_FRICTION_SWEEP, SCHEMA_VERSION
from grasptune.errors import GrasptuneError
from grasptune.geometry.closing_region import ClosingRegions
from grasptune.geometry.force_closure import graspnet_score, sweep_labels
from grasptune.gripper import GripperSpec, spec_from_dict
from grasptune.io.hashing import code_version
from grasptune.io.mesh import ObjectModel
from grasptune.types import Grasps


@dataclass(frozen=True)
class GenerationRecord:
    """What the generate stage stores besides the arrays."""

    method: str
    seed: int
    config: dict
    funnel: dict
    timings: dict
    """Seconds per step so far; the write step and the total are added while writing."""
    started: float
    """``time.perf_counter()`` when the stage started, for the stored total."""


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it to ``path`` only if the block succeeds.

    A symbolic link is followed: the file it names is replaced and the link kept. The new file
    gets the permissions of the file it replaces (a new file the umask's), and both it and its
    folder are flushed to disk around the rename, so that a crash or a power loss leaves the old
    file or the new one under the name, never part of one.
    """
    path = Path(os.path.realpath(path))
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        os.chmod(tmp, _permissions_for(path))  # mkstemp's are the owner's only
        _flush_to_disk(tmp)
        os.replace(tmp, path)
        _flush_to_disk(path.parent)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def _permissions_for(path: Path) -> int:
    """The permission bits a file written to ``path`` gets: those of the file there, or the
    usual ones of a new file (0666 less the umask)."""
    import stat

    with contextlib.suppress(FileNotFoundError):
        return stat.S_IMODE(os.stat(path).st_mode)
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


def _flush_to_disk(path: Path) -> None:
    """``fsync`` a file or a folder (a file system that cannot sync a folder is left as is)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    except OSError:
        if not path.is_dir():
            raise
    finally:
        os.close(fd)


def write_generation(
    path: str | Path,
    obj: ObjectModel,
    gripper: GripperSpec,
    grasps: Grasps,
    regions: ClosingRegions,
    record: GenerationRecord,
    *,
    mass: float | None = None,
) -> None:
    """Write a new dataset file with the generate stage's groups, atomically.

    Args:
        mass: the object's mass, kg (None: not recorded).
    """
    import h5py

    n = len(grasps)
    if len(regions.counts) != n:
        raise ValueError("closing regions and grasps differ in number")
    write_start = time.perf_counter()
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        f.attrs["schema_version"] = SCHEMA_VERSION
        f.attrs["code_version"] = code_version()
        f.attrs["created"] = datetime.now(UTC).isoformat(timespec="seconds")

        g = f.create_group("object")
        mesh = obj.mesh
        properties = mesh.mass_properties  # trimesh: density 1 unless set
        g.attrs.update(
            {
                "name": obj.name,
                "source": obj.source,
                "sha256": obj.sha256,
                "unit_scale": obj.unit_scale,
                "watertight": obj.watertight,
                "volume": float(mesh.volume),
                "area": float(mesh.area),
                "com": np.asarray(properties["center_mass"], dtype=float),
                "inertia_unit_density": np.asarray(properties["inertia"], dtype=float)
                / max(float(properties["density"]), 1e-12),
                "notes": json.dumps(list(obj.notes)),
            }
        )
        if mass is not None:
            g.attrs["mass"] = float(mass)
        _stamp(g, {"units": record.config.get("units")})
        m = g.create_group("mesh")
        _array(m, "vertices", np.asarray(mesh.vertices, dtype=np.float64))
        _array(m, "faces", np.asarray(mesh.faces, dtype=np.int32))

        g = f.create_group("gripper")
        g.attrs["name"] = gripper.name
        g.attrs["spec"] = json.dumps(gripper.to_dict())
        _stamp(g, {"source": record.config.get("gripper")})

        g = f.create_group("grasps")
        _array(g, "poses", grasps.poses)
        _array(g, "widths", grasps.widths)
        _array(g, "contacts", grasps.contacts)
        _array(g, "normals", grasps.normals)
        _array(g, "visit", grasps.visit)
        sampling = record.config.get("sampling") or {}
        g.attrs.update(
            {
                "contact_model": sampling.get("contact_model", "pads"),
                "normal_radius": float(sampling.get("normal_radius", 0.0)),
                "pad_depth": float(sampling.get("pad_depth", 0.0)),
                "method": record.method,
                "seed": record.seed,
                "config": json.dumps(record.config),
                "funnel": json.dumps(record.funnel),
                "code_version": code_version(),
            }
        )
        r = g.create_group("closing_region")
        chunks = (min(max(n, 1), 64), max(regions.points.shape[1], 1), 3)
        _array(r, "points", regions.points, chunks=chunks if n else None)
        _array(r, "counts", regions.counts)
        _stamp(
            r,
            {
                "num_points": int(regions.points.shape[1]),
                "region_spacing": record.config.get("region_spacing"),
                "frame": "grasp",
                "resampling": "without replacement when a region has >= P points, else all "
                "of them plus draws with replacement",
            },
            {"closing_regions": record.timings.get("closing_regions")},
        )

        s = f.create_group("scores")
        fc = s.create_group("force_closure")
        pointnetgpd = sweep_labels(grasps.min_friction, POINTNETGPD_FRICTION_SWEEP)
        graspnet = sweep_labels(grasps.min_friction, GRASPNET_FRICTION_SWEEP)
        _array(fc, "min_friction", grasps.min_friction)
        _array(fc, "pointnetgpd", pointnetgpd)
        _array(fc, "graspnet", graspnet)
        _array(fc, "graspnet_score", graspnet_score(graspnet))
        fc.attrs["pointnetgpd_sweep"] = POINTNETGPD_FRICTION_SWEEP
        fc.attrs["graspnet_sweep"] = GRASPNET_FRICTION_SWEEP
        _stamp(
            fc,
            {
                "model": "two point contacts, Coulomb friction: min mu = tan(max contact angle)",
                "max_friction": record.config.get("sampling", {}).get("max_friction"),
            },
        )
        a = s.create_group("asymmetry")
        _array(a, "weight", regions.asymmetry_weight)
        _array(a, "finger_travel", regions.finger_travel)
        _stamp(a, {"formula": "w = 1 - |d1 - d2| / W", "W": gripper.max_opening})
        now = time.perf_counter()
        timings = {**record.timings, "write": now - write_start, "total": now - record.started}
        f["grasps"].attrs["timings"] = json.dumps(timings)


def _array(group, name: str, data: np.ndarray, chunks=None) -> None:
    """Store an array with a Fletcher-32 checksum per chunk, which HDF5 verifies on every read:
    a damaged byte then fails the read (:func:`open_dataset` turns that into one error line)
    instead of passing on wrong numbers."""
    group.create_dataset(name, data=data, chunks=chunks, fletcher32=True)


def _stamp(group, config: dict, timings: dict | None = None) -> None:
    """Record on a group the config that made it, the code version and its timings."""
    group.attrs["config"] = json.dumps(config)
    group.attrs["code_version"] = code_version()
    if timings is not None:
        group.attrs["timings"] = json.dumps(timings)


#: Members every dataset written by ``generate`` has; the readers rely on them.
REQUIRED_MEMBERS = (
    "object/mesh/vertices",
    "gripper",
    "grasps/poses",
    "grasps/widths",
    "grasps/contacts",
    "grasps/normals",
    "grasps/visit",
    "grasps/closing_region/points",
    "grasps/closing_region/counts",
    "scores/force_closure/min_friction",
    "scores/force_closure/pointnetgpd",
    "scores/asymmetry/weight",
    "scores/asymmetry/finger_travel",
)


def _open(path: str | Path):
    import h5py

    path = Path(path)
    if path.is_dir():
        raise GrasptuneError(f"{path} is a folder, not a dataset file")
    if not path.is_file():
        raise GrasptuneError(f"dataset not found: {path}")
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        reason = (
            "permission denied"
            if not os.access(path, os.R_OK)
            else "not an HDF5 file, or one cut short or damaged"
        )
        raise GrasptuneError(f"cannot read {path} as an HDF5 dataset: {reason}") from exc
    try:
        _check_layout(f, path)
    except (OSError, KeyError, ValueError, RuntimeError) as exc:
        f.close()
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise GrasptuneError(
            f"{path} is damaged: its layout cannot be read ({first}); generate it again"
        ) from None
    except GrasptuneError:
        f.close()
        raise
    return f


def _check_layout(f, path: Path) -> None:
    """Refuse a file that is not a complete dataset this grasptune reads."""
    version = f.attrs.get("schema_version")
    if version is None or "grasps" not in f:
        raise GrasptuneError(f"{path} is not a grasptune dataset")
    if int(version) > SCHEMA_VERSION:
        raise GrasptuneError(
            f"{path} has schema version {int(version)}; this grasptune reads up to "
            f"{SCHEMA_VERSION}, so upgrade grasptune"
        )
    missing = [name for name in REQUIRED_MEMBERS if name not in f]
    attrs = [
        a for a in ("method", "seed", "config", "funnel", "timings") if a not in f["grasps"].attrs
    ]
    if missing or attrs:
        what = ", ".join(missing + [f"grasps attribute {a}" for a in attrs])
        raise GrasptuneError(f"{path} is an incomplete grasptune dataset: missing {what}")


@contextlib.contextmanager
def open_dataset(path: str | Path) -> Iterator[Any]:
    """A checked dataset file (``h5py.File``, read-only) whose damage is one clear error.

    A read that fails inside the block (a chunk whose checksum does not match, a damaged
    header or heap) raises :class:`GrasptuneError` naming the file, so damaged bytes never pass
    as numbers and never end in a traceback.
    """
    f = _open(path)
    try:
        yield f
    except (OSError, KeyError, ValueError, RuntimeError) as exc:
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        if "filter returned failure" in first:  # how HDF5 reports a Fletcher-32 mismatch
            first = "a checksum does not match"
        raise GrasptuneError(
            f"{path} is damaged: its data cannot be read ({first}); generate it again"
        ) from None
    finally:
        f.close()


def verify(path: str | Path) -> None:
    """Read every array of a dataset, so that HDF5 checks every chunk's checksum.

    Files written before the checksums were added are read the same way: a damaged header
    still fails, a damaged number is caught only by the finite checks of the readers.
    """
    import h5py

    with open_dataset(path) as f:
        arrays = []
        f.visititems(
            lambda name, item: arrays.append(item) if isinstance(item, h5py.Dataset) else None
        )
        for item in arrays:
            item[()]


def _finite(path: str | Path, arrays: dict[str, np.ndarray]) -> None:
    """Refuse arrays holding NaN or infinity (damage that no checksum caught)."""
    for name, values in arrays.items():
        if values.dtype.kind == "f" and not np.isfinite(values).all():
            raise GrasptuneError(
                f"{path} is damaged: {name} holds NaN or infinite values; generate it again"
            )


#: Largest deviation of a stored pose's rotation from a proper rotation (|RᵀR − I|, and det +1).
POSE_TOLERANCE = 1e-6


def _rigid(path: str | Path, poses: np.ndarray) -> None:
    """Refuse poses whose rotation is not a proper (right-handed, orthonormal) rotation."""
    rotations = poses[:, :3, :3]
    error = np.abs(np.swapaxes(rotations, 1, 2) @ rotations - np.eye(3)).max(axis=(1, 2))
    bad = np.flatnonzero((error > POSE_TOLERANCE) | (np.linalg.det(rotations) < 0))
    bad = np.union1d(bad, np.flatnonzero(np.abs(poses[:, 3] - [0, 0, 0, 1]).max(axis=1) > 0))
    if len(bad):
        raise GrasptuneError(
            f"{path} is damaged: {len(bad)} grasp pose(s) are not rigid right-handed frames "
            f"(the first: grasp {bad[0]}); generate it again"
        )


def read_grasps(path: str | Path) -> tuple[Grasps, ClosingRegions]:
    """The grasps and closing regions of a dataset (every array checked to be finite, every
    pose a rigid right-handed frame)."""
    members = {
        "poses": "grasps/poses",
        "widths": "grasps/widths",
        "contacts": "grasps/contacts",
        "normals": "grasps/normals",
        "min_friction": "scores/force_closure/min_friction",
        "visit": "grasps/visit",
        "points": "grasps/closing_region/points",
        "counts": "grasps/closing_region/counts",
        "finger_travel": "scores/asymmetry/finger_travel",
        "asymmetry_weight": "scores/asymmetry/weight",
    }
    with open_dataset(path) as f:
        arrays = {key: f[member][()] for key, member in members.items()}
    _finite(path, {members[key]: value for key, value in arrays.items()})
    if arrays["poses"].ndim == 3 and arrays["poses"].shape[1:] == (4, 4):
        _rigid(path, arrays["poses"])
    grasps = Grasps(**{k: arrays[k] for k in ("poses", "widths", "contacts", "normals")},
                    min_friction=arrays["min_friction"], visit=arrays["visit"])  # fmt: skip
    regions = ClosingRegions(
        **{k: arrays[k] for k in ("points", "counts", "finger_travel", "asymmetry_weight")}
    )
    return grasps, regions


#: How schema 1 files placed their contacts (they record no contact model).
SCHEMA1_CONTACTS = {"contact_model": "centre-line", "normal_radius": 0.0, "pad_depth": 0.0}


def contact_model(path: str | Path) -> dict[str, Any]:
    """How a dataset's contacts were placed: ``contact_model`` (``"pads"`` or
    ``"centre-line"``), ``normal_radius`` and ``pad_depth`` (metres; 0 for triangle normals /
    no pads). Schema 1 files give :data:`SCHEMA1_CONTACTS`."""
    with open_dataset(path) as f:
        return _contact_attrs(f["grasps"].attrs)


def _contact_attrs(attrs) -> dict[str, Any]:
    """:func:`contact_model` from the ``/grasps`` group's attributes."""
    if "contact_model" not in attrs:
        return dict(SCHEMA1_CONTACTS)
    return {
        "contact_model": str(attrs["contact_model"]),
        "normal_radius": float(attrs["normal_radius"]),
        "pad_depth": float(attrs["pad_depth"]),
    }


def read_gripper(path: str | Path) -> GripperSpec:
    """The gripper spec a dataset was made for."""
    with open_dataset(path) as f:
        return spec_from_dict(json.loads(f["gripper"].attrs["spec"]), str(path))


def summary(path: str | Path) -> dict[str, Any]:
    """A JSON-ready summary of a dataset (what ``grasptune info --json`` prints), after
    :func:`verify` read every array and the readers checked them (a damaged file is an error,
    not a summary)."""
    verify(path)
    read_grasps(path)
    read_mesh(path)
    with open_dataset(path) as f:
        g = f["grasps"]
        mu = f["scores/force_closure/min_friction"][()]
        labels = f["scores/force_closure/pointnetgpd"][()]
        weight = f["scores/asymmetry/weight"][()]
        obj = f["object"].attrs
        quantiles = (0.0, 0.1, 0.25, 0.5, 0.75, 0.9, 1.0)
        levels, counts = np.unique(labels, return_counts=True)
        timings = json.loads(g.attrs["timings"])
        data = {
            "file": str(Path(path)),
            "schema_version": int(f.attrs["schema_version"]),
            "code_version": str(f.attrs["code_version"]),
            "object": str(obj["name"]),
            "object_details": {
                "source": str(obj["source"]),
                "sha256": str(obj["sha256"]),
                "unit_scale": float(obj["unit_scale"]),
                "watertight": bool(obj["watertight"]),
                "volume_m3": float(obj["volume"]) if "volume" in obj else None,
                "mass_kg": float(obj["mass"]) if "mass" in obj else None,
                "extents_m": np.ptp(f["object/mesh/vertices"][()], axis=0).round(6).tolist(),
                "notes": json.loads(obj["notes"]),
            },
            "gripper": str(f["gripper"].attrs["name"]),
            "method": str(g.attrs["method"]),
            "seed": int(g.attrs["seed"]),
            "num_grasps": len(mu),
            "region_points": int(g["closing_region/points"].shape[1]),
            "min_friction_quantiles": {
                f"q{int(q * 100):02d}": (float(np.quantile(mu, q)) if len(mu) else None)
                for q in quantiles
            },
            "pointnetgpd_labels": {f"{lv:g}": int(c) for lv, c in zip(levels, counts)},
            "asymmetry_weight_mean": float(weight.mean()) if len(weight) else None,
            "width_mean_m": float(g["widths"][()].mean()) if len(mu) else None,
            "contacts": _contact_attrs(g.attrs),
            "funnel": json.loads(g.attrs["funnel"]),
            "config": json.loads(g.attrs["config"]),
            "timings": {"generate": timings},
            "wall_s": {"generate": float(timings["total"])},
        }
        sims = _sim_entries(f)
        if sims:
            data.update(sims)
            data["wall_s"]["simulate"] = sims["sim"]["wall_s"]
        return data


def _sim_entries(f) -> dict[str, Any]:
    """``sim`` (the newest simulation result) and ``sims`` (all of them, by protocol)."""
    names = _sim_names(f)
    if not names:
        return {}
    sims = {name: _sim_summary(f[f"scores/sim/{name}"]) for name in names}
    return {"sim": sims[names[-1]], "sims": sims}


def read_mesh(path: str | Path):
    """The checked object mesh stored in a dataset (``trimesh.Trimesh``, metres)."""
    import trimesh

    with open_dataset(path) as f:
        vertices = f["object/mesh/vertices"][()]
        faces = f["object/mesh/faces"][()]
        name = str(f["object"].attrs["name"])
        mass = f["object"].attrs.get("mass")
    _finite(path, {"object/mesh/vertices": vertices})
    if len(faces) and (faces.min() < 0 or faces.max() >= len(vertices)):
        raise GrasptuneError(f"{path} is damaged: its mesh faces name missing vertices")
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    mesh.metadata["name"] = name
    if mass is not None:
        mesh.metadata["mass"] = float(mass)
    return mesh


def object_mass(path: str | Path) -> float | None:
    """The object's mass recorded in a dataset, kg (None when the file has none)."""
    with open_dataset(path) as f:
        mass = f["object"].attrs.get("mass")
    return None if mass is None else float(mass)


def read_scores(path: str | Path) -> dict[str, np.ndarray]:
    """The static scores the simulation stage combines: min_friction, asymmetry weight, travel."""
    with open_dataset(path) as f:
        scores = {
            "min_friction": f["scores/force_closure/min_friction"][()],
            "asymmetry_weight": f["scores/asymmetry/weight"][()],
            "finger_travel": f["scores/asymmetry/finger_travel"][()],
            "poses": f["grasps/poses"][()],
        }
    _finite(
        path,
        {
            "scores/force_closure/min_friction": scores["min_friction"],
            "scores/asymmetry/weight": scores["asymmetry_weight"],
            "scores/asymmetry/finger_travel": scores["finger_travel"],
            "grasps/poses": scores["poses"],
        },
    )
    if scores["poses"].ndim == 3 and scores["poses"].shape[1:] == (4, 4):
        _rigid(path, scores["poses"])
    return scores


SIM_ARRAYS = (
    "held",
    "failure",
    "close_shift",
    "close_rotation",
    "slip",
    "slip_rotation",
    "sim_time",
    "score",
)


def sim_groups(path: str | Path) -> list[str]:
    """Names of the simulation results in a dataset, oldest first."""
    with open_dataset(path) as f:
        return _sim_names(f)


def _sim_names(f) -> list[str]:
    if "scores/sim" not in f:
        return []
    group = f["scores/sim"]
    return sorted(group, key=lambda k: (str(group[k].attrs.get("created", "")), k))


def write_sim_scores(
    path: str | Path,
    name: str,
    arrays: dict[str, np.ndarray],
    attrs: dict[str, Any],
    *,
    overwrite: bool = False,
) -> None:
    """Add ``/scores/sim/<name>`` to a dataset, atomically; nothing else in the file changes.

    The file is copied beside itself, the group is added to the copy, and the copy replaces the
    original, so an interrupted write leaves the original as it was.
    """
    import shutil

    import h5py

    path = Path(path)
    with open_dataset(path) as f:
        n = len(f["grasps/poses"])
        exists = f"scores/sim/{name}" in f
    if exists and not overwrite:
        raise GrasptuneError(
            f"{path} already holds simulation results '{name}'; use --overwrite to replace them"
        )
    missing = [k for k in SIM_ARRAYS if k not in arrays]
    if missing or any(len(arrays[k]) != n for k in SIM_ARRAYS):
        raise ValueError(f"simulation arrays must all have {n} rows; missing {missing}")
    with atomic_path(path) as tmp:
        shutil.copyfile(path, tmp)
        with h5py.File(tmp, "a") as f:
            parent = f.require_group("scores/sim")
            if name in parent:
                del parent[name]
            g = parent.create_group(name)
            for key in SIM_ARRAYS:
                _array(g, key, np.asarray(arrays[key]))
            for key, value in attrs.items():
                g.attrs[key] = json.dumps(value) if isinstance(value, dict | list) else value
            g.attrs["code_version"] = code_version()
            g.attrs["created"] = datetime.now(UTC).isoformat(timespec="microseconds")


def read_sim(path: str | Path, name: str | None = None) -> dict[str, Any]:
    """Arrays and attributes of one simulation result (the newest when ``name`` is None)."""
    with open_dataset(path) as f:
        names = _sim_names(f)
        if not names:
            raise GrasptuneError(f"{path} holds no simulation results; run grasptune simulate")
        name = name or names[-1]
        if name not in names:
            raise GrasptuneError(
                f"{path} has no simulation results '{name}' (it has: {', '.join(names)})"
            )
        g = f[f"scores/sim/{name}"]
        out: dict[str, Any] = {k: g[k][()] for k in SIM_ARRAYS}
        out["simulated"] = simulated(out["failure"])
        out["name"] = name
        out["attrs"] = {k: _attr(v) for k, v in g.attrs.items()}
        return out


def simulated(failure: np.ndarray) -> np.ndarray:
    """(N,) bool: the grasps a simulation ran, of its (N,) ``failure`` codes (those past
    ``simulate --limit`` are stored as -1)."""
    return np.asarray(failure) >= 0


def _attr(value):
    if isinstance(value, bytes):
        value = value.decode()
    if isinstance(value, str) and value[:1] in "{[":
        with contextlib.suppress(json.JSONDecodeError):
            return json.loads(value)
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


def _sim_summary(g) -> dict[str, Any]:
    attrs = {k: _attr(v) for k, v in g.attrs.items()}
    ran = simulated(g["failure"][()])
    held = g["held"][()][ran]
    score = g["score"][()][ran]
    timings = attrs.get("timings", {})
    return {
        "protocol": g.name.rsplit("/", 1)[-1],
        "trials": len(held),
        "grasps": len(ran),
        "held": int(held.sum()),
        "held_rate": float(held.mean()) if len(held) else 0.0,
        "outcomes": attrs.get("outcomes"),
        "score_mean": float(score.mean()) if len(score) else 0.0,
        "force_limit": attrs.get("protocol", {}).get("force_limit"),
        "mass": attrs.get("mass"),
        "friction": attrs.get("friction"),
        "engine": attrs.get("engine"),
        "trials_per_second": attrs.get("trials_per_second"),
        "timings": timings,
        "wall_s": float(timings.get("total", 0.0)),
    }
