"""Shared fixtures: small analytic objects, gripper specs and the shared real meshes."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import trimesh

from grasptune.gripper import GripperSpec, load_gripper

REPO = Path(__file__).resolve().parents[1]


def shared_objects_dir() -> Path | None:
    """The shared YCB scans: $GRASPTUNE_SHARED_OBJECTS, else ../shared/objects beside the repo."""
    env = os.environ.get("GRASPTUNE_SHARED_OBJECTS")
    candidates = [Path(env)] if env else []
    candidates += [REPO.parent / "shared" / "objects", REPO / "shared" / "objects"]
    for path in candidates:
        if path.is_dir() and any(path.glob("*.obj")):
            return path
    return None


def shared_meshes() -> list[Path]:
    folder = shared_objects_dir()
    return sorted(folder.glob("*.obj")) if folder else []


@pytest.fixture(scope="session")
def franka() -> GripperSpec:
    return load_gripper("franka")


@pytest.fixture(scope="session")
def box_gripper() -> GripperSpec:
    """A simple gripper with round numbers (metres)."""
    return GripperSpec(
        name="test",
        max_opening=0.08,
        pad_length=0.02,
        pad_width=0.02,
        finger_length=0.05,
        finger_thickness=0.01,
        palm_depth=0.03,
        palm_width=0.12,
        palm_height=0.04,
    )


@pytest.fixture()
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


def facing_walls(count: int, rng: np.random.Generator, points: int = 64) -> np.ndarray:
    """(count, points, 3) float32 closing regions of two walls facing the pads (y = ±w/2, random
    widths 2-6 cm, across the 17.8 × 18 mm pad face), with 1 mm noise; metres, grasp frame."""
    half = rng.uniform(0.01, 0.03, count)
    u = rng.uniform(-1, 1, (count, points, 2)) * np.array([0.0089, 0.009])
    side = rng.choice([-1.0, 1.0], (count, points))
    walls = np.stack([u[..., 0], side * half[:, None], u[..., 1]], axis=-1)
    return (walls + rng.normal(0, 0.001, walls.shape)).astype(np.float32)


def write_mesh(mesh: trimesh.Trimesh, path: Path) -> Path:
    mesh.export(path)
    return path


@pytest.fixture()
def box_file(tmp_path) -> Path:
    """A 40 x 60 x 100 mm box, off-centre, as OBJ."""
    box = trimesh.creation.box(extents=(0.04, 0.06, 0.10))
    box.apply_translation((0.3, -0.2, 0.05))
    return write_mesh(box, tmp_path / "box.obj")


@pytest.fixture(scope="session")
def box_and_can_datasets(tmp_path_factory) -> list[Path]:
    """Datasets of a 4 × 6 × 10 cm box and a 3 cm-radius, 10 cm cylinder: 300 orientation-method
    grasps each, seed 1, no simulation (read only: tests write their outputs elsewhere)."""
    from grasptune.cli import main

    folder = tmp_path_factory.mktemp("box_and_can")
    paths = []
    for name, mesh in (
        ("box", trimesh.creation.box((0.04, 0.06, 0.10))),
        ("can", trimesh.creation.cylinder(radius=0.03, height=0.1, sections=48)),
    ):
        mesh.export(folder / f"{name}.obj")
        out = folder / f"{name}.h5"
        args = ["generate", str(folder / f"{name}.obj"), "--out", str(out)]
        assert main([*args, "--num-grasps", "300", "--seed", "1"]) == 0
        paths.append(out)
    return paths
