"""Read a run folder into what the report draws: plain arrays and dicts, nothing visual.

The run folder and its ``summary.json`` are described in :mod:`grasptune.workflow.layout`. The
report needs ``summary.json``; everything else is optional, and what is missing is listed in
:attr:`RunData.missing` (one sentence each) for the page to say so: a run that stopped after
``generate`` has no simulation, baseline, model or evaluation yet.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from grasptune.errors import GrasptuneError
from grasptune.gripper import GripperSpec
from grasptune.sim.scoring import force_closure_quality
from grasptune.types import FAILURE_REASONS
from grasptune.workflow.layout import STAGES, SUMMARY_VERSION, RunLayout

NOT_SIMULATED = -1
"""``failure`` of a grasp the simulation skipped (past ``--limit``), as the dataset stores it."""


@dataclass(frozen=True)
class SimData:
    """One ``/scores/sim/<protocol>`` group.

    Attributes:
        name: the group's name (e.g. ``lift_turn_25N``).
        held: (N,) bool, the object stayed in the hand.
        failure: (N,) int, index into ``reasons``; :data:`NOT_SIMULATED` where not simulated.
        score: (N,) float in [0, 1], the rescored quality (0 for failed trials).
        reasons: names of the failure indices (``reasons[0] == "held"``).
        attrs: the group's attributes (protocol, mass, friction, timings, ...).
    """

    name: str
    held: np.ndarray
    failure: np.ndarray
    score: np.ndarray
    reasons: tuple[str, ...]
    attrs: dict[str, Any]

    @property
    def simulated(self) -> np.ndarray:
        """(N,) bool, the grasp was simulated."""
        return self.failure != NOT_SIMULATED

    def outcome_counts(self) -> dict[str, int]:
        """Simulated grasps per outcome (``held`` and each failure reason), in reason order."""
        counts = np.bincount(self.failure[self.simulated], minlength=len(self.reasons))
        return {reason: int(c) for reason, c in zip(self.reasons, counts)}


@dataclass(frozen=True)
class DatasetData:
    """What the report uses of one dataset file.

    Attributes:
        path: the file.
        info: :func:`grasptune.io.dataset.summary` of it (method, funnel, config, timings, ...).
        min_friction: (N,) float, minimal friction coefficient of force closure.
        poses: (N, 4, 4) float, grasp frames in the object frame, metres (None for a baseline).
        finger_travel: (N, 2) float, metres, d1 (−y finger) and d2 (+y finger) to first contact.
        vertices, faces: (V, 3) float metres and (F, 3) int, the object mesh (None for a baseline).
        gripper: the gripper the dataset was made for.
        sim: the simulation result the run chose, or None.
    """

    path: Path
    info: dict[str, Any]
    min_friction: np.ndarray
    poses: np.ndarray | None
    finger_travel: np.ndarray | None
    vertices: np.ndarray | None
    faces: np.ndarray | None
    gripper: GripperSpec | None
    sim: SimData | None

    def __len__(self) -> int:
        return len(self.min_friction)

    @cached_property
    def fc_quality(self) -> np.ndarray:
        """(N,) float in [0, 1], ``1 − μ/μ_max`` (the static factor of the rescore)."""
        return force_closure_quality(self.min_friction)


@dataclass(frozen=True)
class RunData:
    """A run folder as the report sees it.

    Attributes:
        root: the run folder.
        summary: ``summary.json`` as read.
        name: the object's name.
        dataset: the orientation-method dataset (with the sim group), or None.
        baseline: the antipodal baseline dataset (arrays of scores only), or None.
        missing: one sentence per optional part that is not there yet.
    """

    root: Path
    summary: dict[str, Any]
    name: str
    dataset: DatasetData | None
    baseline: DatasetData | None
    missing: tuple[str, ...] = field(default=())

    @property
    def evaluation(self) -> dict[str, Any] | None:
        """``summary["evaluation"]`` when it has both ``before`` and ``after``, else None."""
        return _evaluation(self.summary)

    @property
    def stages(self) -> dict[str, dict[str, Any]]:
        """``summary["stages"]``: the stages that ran, in :data:`STAGES` order, each a dict."""
        stages = self.summary.get("stages")
        if not isinstance(stages, dict):
            return {}
        order = [k for k in STAGES if k in stages] + [k for k in stages if k not in STAGES]
        return {k: stages[k] for k in order if isinstance(stages[k], dict)}

    @property
    def report_path(self) -> Path:
        """Where the report goes by default: ``files.report`` of the summary, else report.html."""
        default = RunLayout(self.root, self.name).report
        return _run_file(self.root, self.summary, "report", default) or default


def _evaluation(summary: dict[str, Any]) -> dict[str, Any] | None:
    ev = summary.get("evaluation")
    if isinstance(ev, dict) and isinstance(ev.get("before"), dict) and ev.get("after"):
        return ev
    return None


def read_summary(run_dir: str | Path) -> dict[str, Any]:
    """``summary.json`` of a run folder, checked to be a summary this grasptune reads."""
    root = Path(run_dir)
    if not root.exists():
        raise GrasptuneError(f"run folder not found: {root}")
    if not root.is_dir():
        raise GrasptuneError(
            f"{root} is not a folder; give the run folder that grasptune run wrote "
            "(it holds summary.json)"
        )
    path = root / "summary.json"
    if not path.is_file():
        raise GrasptuneError(
            f"{root} is not a grasptune run folder: it has no summary.json (grasptune run "
            "writes it after every stage)"
        )
    try:
        summary = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise GrasptuneError(
            f"{path} is not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})"
        ) from None
    except (OSError, UnicodeDecodeError) as exc:
        reason = getattr(exc, "strerror", None) or exc
        raise GrasptuneError(f"cannot read {path}: {reason}") from None
    if not isinstance(summary, dict):
        raise GrasptuneError(f"{path} must hold a JSON object, not {type(summary).__name__}")
    version = summary.get("summary_version")
    if not isinstance(version, int):
        raise GrasptuneError(f"{path} has no summary_version; it was not written by grasptune run")
    if version > SUMMARY_VERSION:
        raise GrasptuneError(
            f"{path} has summary version {version}; this grasptune reads up to "
            f"{SUMMARY_VERSION}, so upgrade grasptune"
        )
    if not isinstance(summary.get("object"), str) or not summary["object"]:
        raise GrasptuneError(f"{path} names no object (its 'object' field)")
    return summary


def _run_file(root: Path, summary: dict, key: str, default: Path | None) -> Path | None:
    """A file the summary lists under ``files`` (relative to the run folder), else ``default``."""
    files = summary.get("files")
    if isinstance(files, dict) and key in files:
        value = files[key]
        if value is None:
            return None
        return root / value  # an absolute path stays absolute
    return default


def _check_written(summary: dict, stage: str, key: str, path: Path | None) -> None:
    """Refuse a run whose summary records ``stage`` but whose file ``key`` is gone: a report
    without it would silently drop what the file holds (scores, the 3D view)."""
    stages = summary.get("stages")
    if isinstance(stages, dict) and stage in stages and path is not None and not path.is_file():
        raise GrasptuneError(
            f"{path} is missing, though the run's {stage} stage wrote it (summary.json, "
            f"files.{key}); run grasptune run again to remake it"
        )


def load_run(run_dir: str | Path) -> RunData:
    """Read a run folder: its summary, the dataset with its simulation, and the baseline."""
    root = Path(run_dir)
    summary = read_summary(root)
    name = summary["object"]
    layout = RunLayout(root, name)
    missing: list[str] = []

    dataset = None
    dataset_path = _run_file(root, summary, "dataset", layout.dataset)
    _check_written(summary, "generate", "dataset", dataset_path)
    if dataset_path is None or not dataset_path.is_file():
        missing.append(
            "No grasp dataset yet (the generate stage has not run): no scores and no 3D view."
        )
    else:
        sim_group = (summary.get("sim") or {}).get("group")
        dataset = read_dataset(dataset_path, sim_group=sim_group, geometry=True)
        if dataset.sim is None:
            missing.append(
                "No simulation results yet (the simulate stage has not run): no rescored "
                "quality, held rate or outcomes."
            )
        elif sim_group and dataset.sim.name != sim_group:
            missing.append(
                f"The summary names simulation results '{sim_group}', which the dataset does "
                f"not hold; shown instead: '{dataset.sim.name}'."
            )

    baseline = None
    baseline_path = _run_file(root, summary, "baseline", layout.baseline)
    _check_written(summary, "baseline", "baseline", baseline_path)
    if baseline_path is None or not baseline_path.is_file():
        missing.append(
            "No antipodal baseline (its stage has not run or was switched off): no timing "
            "comparison against it."
        )
    else:
        baseline = read_dataset(baseline_path, sim_group=None, geometry=False)

    if not summary.get("training"):
        missing.append("No fine-tuning yet (the finetune stage has not run).")
    if _evaluation(summary) is None:
        missing.append(
            "No evaluation yet (the evaluate stage has not run): no success rates before and "
            "after fine-tuning."
        )
    return RunData(root, summary, name, dataset, baseline, tuple(missing))


def read_dataset(path: Path, *, sim_group: str | None, geometry: bool) -> DatasetData:
    """One dataset's scores; with ``geometry``, also its mesh, poses, gripper and simulation.

    ``sim_group`` picks the simulation result (the newest when it is None or absent).
    """
    from grasptune.io.dataset import read_gripper, read_mesh, read_scores, read_sim, sim_groups
    from grasptune.io.dataset import summary as dataset_summary

    info = dataset_summary(path)
    scores = read_scores(path)
    poses = travel = vertices = faces = gripper = sim = None
    if geometry:
        poses = np.asarray(scores["poses"], dtype=float)
        travel = np.asarray(scores["finger_travel"], dtype=float)
        mesh = read_mesh(path)
        vertices, faces = np.asarray(mesh.vertices), np.asarray(mesh.faces)
        gripper = read_gripper(path)
        groups = sim_groups(path)
        if groups:
            raw = read_sim(path, sim_group if sim_group in groups else None)
            reasons = raw["attrs"].get("failure_reasons") or FAILURE_REASONS
            sim = SimData(
                name=raw["name"],
                held=np.asarray(raw["held"], dtype=bool),
                failure=np.asarray(raw["failure"], dtype=int),
                score=np.asarray(raw["score"], dtype=float),
                reasons=tuple(str(r) for r in reasons),
                attrs=raw["attrs"],
            )
    return DatasetData(
        path=path,
        info=info,
        min_friction=np.asarray(scores["min_friction"], dtype=float),
        poses=poses,
        finger_travel=travel,
        vertices=vertices,
        faces=faces,
        gripper=gripper,
        sim=sim,
    )


def funnel_stages(funnel: dict[str, Any]) -> list[tuple[str, int]]:
    """(label, candidates left) after each step of a generation funnel, in order."""
    tried = int(funnel.get("tried", 0))
    steps = [("tried", tried)]
    left = tried
    for name, removed in (funnel.get("removed") or {}).items():
        left -= int(removed)
        steps.append((f"after {name.replace('_', ' ')}", left))
    if "distinct" in funnel and int(funnel["distinct"]) != left:  # else the last step says it
        steps.append(("distinct", int(funnel["distinct"])))
    if "kept" in funnel:
        steps.append(("kept", int(funnel["kept"])))
    return steps


def method_funnels(run: RunData) -> list[tuple[str, dict]]:
    """(label, funnel) of the orientation method and, when there is one, the baseline."""
    out = []
    for m in methods(run):
        funnel = m.funnel or (m.dataset.info["funnel"] if m.dataset else None)
        if funnel:
            out.append((m.label, funnel))
    return out


def generation_seconds(run: RunData) -> dict[str, tuple[float, int]]:
    """Generation wall time and grasp count: ``{"orientation": (s, n), "antipodal": (s, n)}``."""
    out: dict[str, tuple[float, int]] = {}
    for m in methods(run):
        n = m.num_grasps or (len(m.dataset) if m.dataset else 0)
        seconds = m.wall_s
        if seconds is None and m.dataset is not None:
            seconds = m.dataset.info["wall_s"].get("generate")
        if seconds is not None and n:
            out[m.key] = (float(seconds), int(n))
    return out


class _Method(NamedTuple):
    """What the summary says of one generation method (None where it says nothing)."""

    key: str
    label: str
    num_grasps: Any
    wall_s: Any
    funnel: Any
    dataset: DatasetData | None


def methods(run: RunData) -> tuple[_Method, _Method]:
    """The orientation method (grasp count and funnel at the summary's top level, timing under
    ``generate``) and the antipodal baseline (all under ``baseline``)."""
    s = run.summary
    base = s.get("baseline") or {}
    return (
        _Method(
            "orientation",
            "orientation (this run)",
            s.get("num_grasps"),
            (s.get("generate") or {}).get("wall_s"),
            s.get("funnel"),
            run.dataset,
        ),
        _Method(
            "antipodal",
            "antipodal baseline",
            base.get("num_grasps"),
            base.get("wall_s"),
            base.get("funnel"),
            run.baseline,
        ),
    )
