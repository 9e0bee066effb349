"""Parallel-jaw gripper specification and its geometry in the grasp frame.

A gripper is described by a small YAML file (``grippers/<name>.yaml`` in the package, or any path
a user passes). Every field is a length in metres, a force in newtons or a speed in m/s.

Grasp frame (``DESIGN.md``): origin at the centre of the closing region, **x** the approach
(palm towards object), **y** the closing axis, **z** = x × y along the finger's width.

Geometry derived from the spec, all in the grasp frame:

* closing region: x ∈ [−L/2, L/2], y ∈ [−W/2, W/2], z ∈ [−H/2, H/2] with L = ``pad_length``,
  W = ``max_opening``, H = ``pad_width`` (``DESIGN.md``);
* the pads sit at the finger tips, so the tips are at x = +L/2 and each finger is a box
  x ∈ [L/2 − ``finger_length``, L/2], of thickness ``finger_thickness`` just outside ±W/2 when open;
* the palm (hand base) is a box behind the fingers: x ∈ [L/2 − finger_length − ``palm_depth``,
  L/2 − finger_length], y and z centred, extents ``palm_width`` (along y) and ``palm_height``
  (along z).

Refinement of ``DESIGN.md``: the spec names the finger length separately from the pad length, since
the finger body behind the pads collides with the object too (a prototype with 2 cm fingers found
far too many grasps that a real hand cannot reach).
"""

from __future__ import annotations

import math
from dataclasses import MISSING, asdict, dataclass, fields
from importlib import resources
from pathlib import Path
from typing import NamedTuple

import numpy as np

from grasptune.errors import GrasptuneError

SPEC_VERSION = 1


class GripperBoxes(NamedTuple):
    """Axis-aligned boxes in the grasp frame, each as (lo, hi) corners, metres.

    Attributes:
        closing_region: (2, 3) the box swept by the pads.
        collision: (3, 2, 3) palm, left finger (−y side), right finger (+y side), fingers open.
    """

    closing_region: np.ndarray
    collision: np.ndarray


@dataclass(frozen=True)
class GripperSpec:
    """A parallel-jaw gripper, in SI units. See the module docstring for the frame."""

    name: str
    max_opening: float
    """W: largest distance between the pads, metres."""
    pad_length: float
    """L: extent of the contact pad along the approach x, metres."""
    pad_width: float
    """H: extent of the pad along z (the finger's width), metres."""
    finger_length: float
    """Finger length along x from the palm face to the tip, metres (>= pad_length)."""
    finger_thickness: float
    """Finger thickness along the closing axis y, metres."""
    palm_depth: float
    """Palm (hand base) extent along x, metres."""
    palm_width: float
    """Palm extent along the closing axis y, metres."""
    palm_height: float
    """Palm extent along z, metres."""
    force_limit: float = 25.0
    """Finger force cap used in simulation, newtons (the method's 25 N)."""
    finger_speed: float = 0.05
    """Closing speed of each finger, m/s."""
    description: str = ""
    spec_version: int = SPEC_VERSION

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip():
            raise GrasptuneError(f"gripper name must be a non-empty text, got {self.name!r}")
        lengths = (
            "max_opening",
            "pad_length",
            "pad_width",
            "finger_length",
            "finger_thickness",
            "palm_depth",
            "palm_width",
            "palm_height",
            "force_limit",
            "finger_speed",
        )
        for key in lengths:
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise GrasptuneError(
                    f"gripper '{self.name}': {key} must be a number, got {value!r}"
                )
            if not math.isfinite(value) or value <= 0:
                raise GrasptuneError(
                    f"gripper '{self.name}': {key} must be a positive finite number, got {value}"
                )
        if self.max_opening > 0.5:
            raise GrasptuneError(
                f"gripper '{self.name}': max_opening {self.max_opening} m is not a hand-held "
                "gripper's; lengths are in metres (did you write millimetres?)"
            )
        if self.pad_length > self.finger_length:
            raise GrasptuneError(
                f"gripper '{self.name}': pad_length {self.pad_length} m exceeds finger_length "
                f"{self.finger_length} m; the pads are part of the fingers"
            )
        if self.spec_version != SPEC_VERSION:
            raise GrasptuneError(
                f"gripper '{self.name}': spec_version {self.spec_version} is not supported "
                f"(this grasptune reads version {SPEC_VERSION})"
            )

    @property
    def finger_base_x(self) -> float:
        """x of the palm face (where the fingers start), grasp frame, metres."""
        return self.pad_length / 2 - self.finger_length

    def boxes(self) -> GripperBoxes:
        """The closing region and the collision boxes of the open gripper, grasp frame."""
        half_l, half_w, half_h = self.pad_length / 2, self.max_opening / 2, self.pad_width / 2
        base = self.finger_base_x
        closing = np.array([[-half_l, -half_w, -half_h], [half_l, half_w, half_h]])
        palm = [
            [base - self.palm_depth, -self.palm_width / 2, -self.palm_height / 2],
            [base, self.palm_width / 2, self.palm_height / 2],
        ]
        left = [
            [base, -half_w - self.finger_thickness, -half_h],
            [half_l, -half_w, half_h],
        ]
        right = [
            [base, half_w, -half_h],
            [half_l, half_w + self.finger_thickness, half_h],
        ]
        return GripperBoxes(closing, np.array([palm, left, right], dtype=float))

    def to_dict(self) -> dict:
        """All fields, for storing with a dataset."""
        return asdict(self)


BUILTIN_DIR = "grippers"
DEFAULT_GRIPPER = "franka"


def builtin_gripper_names() -> list[str]:
    """Names of the gripper specs shipped with the package."""
    folder = resources.files("grasptune") / BUILTIN_DIR
    return sorted(p.name[: -len(".yaml")] for p in folder.iterdir() if p.name.endswith(".yaml"))


def spec_from_dict(data: dict, source: str) -> GripperSpec:
    """Build and validate a spec from a mapping (as read from YAML)."""
    if not isinstance(data, dict):
        raise GrasptuneError(f"gripper spec {source}: expected a mapping of fields, got {data!r}")
    known = {f.name for f in fields(GripperSpec)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise GrasptuneError(
            f"gripper spec {source}: unknown field(s) {', '.join(unknown)}; "
            f"valid fields: {', '.join(sorted(known))}"
        )
    if "name" not in data and source.lower().endswith((".yaml", ".yml")):
        data = {**data, "name": Path(source).stem}  # a spec file names its gripper by default
    required = [f.name for f in fields(GripperSpec) if f.default is MISSING and f.name not in data]
    if required:
        raise GrasptuneError(f"gripper spec {source}: missing field(s) {', '.join(required)}")
    return GripperSpec(**data)


def load_gripper(name_or_path: str | Path) -> GripperSpec:
    """Load a built-in gripper by name (``franka``, ``robotiq_2f85``) or a YAML file by path."""
    import yaml

    text: str
    source = str(name_or_path)
    path = Path(name_or_path)
    if path.suffix in (".yaml", ".yml") or path.exists():
        if not path.is_file():
            raise GrasptuneError(f"gripper spec file not found: {path}")
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            raise GrasptuneError(
                f"gripper spec {path} is not a text file; give a YAML spec (metres, newtons) "
                "or a built-in gripper name"
            ) from None
        except OSError as exc:
            raise GrasptuneError(
                f"cannot read gripper spec {path}: {exc.strerror or exc}"
            ) from None
    else:
        names = builtin_gripper_names()
        if source not in names:
            raise GrasptuneError(
                f"unknown gripper '{source}'; built-in grippers: {', '.join(names)} "
                "(or pass the path of a YAML spec)"
            )
        text = (resources.files("grasptune") / BUILTIN_DIR / f"{source}.yaml").read_text()
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or "syntax error"
        raise GrasptuneError(f"gripper spec {source} is not valid YAML{where}: {problem}") from None
    return spec_from_dict(data, source)
