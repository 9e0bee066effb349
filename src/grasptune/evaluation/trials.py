"""Grasp success in simulation: the stand-in for the paper's real-robot trials.

One trial (seeded by ``(seed, trial)``, so every model meets the same poses and the same views):

1. the object is dropped in a random stable pose on a table and settles
   (:class:`grasptune.sim.tabletop.TabletopSim`);
2. a D435-like camera 0.45–0.7 m away, 35–65° above the table, takes one depth view
   (:func:`grasptune.plan.cloud.capture_cloud`), downsampled at 3 mm with normals;
3. GPG samples hand candidates on that cloud (:func:`grasptune.plan.candidates.sample_candidates`:
   no collision with the cloud or the table);
4. a scorer ranks the candidates (the network on their closing regions, or a reference);
5. the best one is executed in MuJoCo with the table present: approach 10 cm along the approach
   axis, close with the force cap (25 N), lift 15 cm, hold. Success = the object is still held.

An object's success rate comes with a 95 % Wilson score interval (exact enough at 30 trials,
unlike the normal approximation, and never outside [0, 1]).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from grasptune import defaults
from grasptune.constants import PHYSICS_SETTINGS
from grasptune.errors import GrasptuneError
from grasptune.evaluation.statistics import wilson_interval
from grasptune.learn.truth import DECOMPOSITION_BLOCK, TRUTH_SPACING, decomposition_blocks
from grasptune.plan.candidates import Candidates
from grasptune.plan.planner import NUM_SAMPLES
from grasptune.plan.scoring import KnownObject, Scorer, true_min_friction

NO_CANDIDATE = "no_candidate"
"""Trial outcome when the sampler finds no collision-free hand in the view."""


#: Largest evaluation seed, as training's (numpy's legacy seeding takes 32 bits).
MAX_EVALUATION_SEED = 2**32 - 1


@dataclass(frozen=True)
class EvaluateConfig:
    """Evaluation settings.

    Attributes:
        trials: trials per object.
        seed: seeds the poses, views, noise and sampling (trial t uses ``(seed, t)``).
        num_samples: cloud points GPG grows hands from per view.
        density: object density, kg/m³ (used when ``mass`` is None; None: the simulation
            default).
        mass: object mass, kg (None: from ``density``).
        gripper: built-in gripper name or YAML path.
        ceiling: K, the candidates executed per trial after the scorer's pick, in the
            reference order of :func:`ceiling_order` (0: the pick only).
        physics: ``nominal`` or ``perturbed`` (:mod:`grasptune.learn.variation`).
        ceiling_draws: R, further physics draws from the perturbed ranges under which the picks
            and the ceiling candidates of every trial run again
            (:func:`grasptune.learn.variation.further_draw`), giving each its hold rate: the
            expected success of each pick and the best expected one (0: none; at least 2, as
            the best candidate is chosen on half of them and measured on the other half).
    """

    trials: int = defaults.TRIALS
    seed: int = defaults.SEED
    num_samples: int = NUM_SAMPLES
    density: float | None = None
    mass: float | None = None
    gripper: str = defaults.GRIPPER
    ceiling: int = defaults.EVALUATE_CEILING
    physics: str = defaults.PHYSICS
    ceiling_draws: int = 0

    def __post_init__(self) -> None:
        if self.trials < 1:
            raise GrasptuneError(f"--trials (trials) must be at least 1, got {self.trials}")
        if self.num_samples < 1:
            raise GrasptuneError(f"num_samples must be at least 1, got {self.num_samples}")
        if self.ceiling < 0:
            raise GrasptuneError(f"--ceiling (ceiling) must be 0 or more, got {self.ceiling}")
        if not 0 <= self.seed <= MAX_EVALUATION_SEED:
            raise GrasptuneError(
                f"--seed (seed) must be between 0 and {MAX_EVALUATION_SEED:,}, got {self.seed}"
            )
        if self.mass is not None and self.density is not None:
            raise GrasptuneError("give the object's mass or its density, not both")
        if self.mass is not None and not (np.isfinite(self.mass) and self.mass > 0):
            raise GrasptuneError(f"mass must be a positive number of kg, got {self.mass}")
        if self.physics not in PHYSICS_SETTINGS:
            raise GrasptuneError(
                f"physics must be one of {', '.join(PHYSICS_SETTINGS)}, got {self.physics!r}"
            )
        if self.ceiling_draws == 1 or self.ceiling_draws < 0:
            raise GrasptuneError(
                f"--ceiling-draws (ceiling_draws) must be 0 or at least 2, got {self.ceiling_draws}"
            )
        if self.ceiling_draws and self.physics != "perturbed":
            raise GrasptuneError(
                "ceiling draws come from the perturbed ranges: use perturbed physics"
            )


def ceiling_order(candidates: Candidates, known: KnownObject) -> np.ndarray:
    """The fixed order in which a trial's further candidates are executed for its ceiling.

    Candidates clear of the true, posed mesh (:func:`grasptune.learn.truth.truth_collisions`)
    come first, each group by the smallest friction μ at which the true mesh force-closes them
    (:func:`true_min_friction`), ties by index: the reference ranking of a scorer that knows the
    object, independent of the models compared, so both meet the same further candidates.

    Returns:
        (M,) int candidate indices.
    """
    collided = known.truth_collisions(candidates.poses)
    mu = true_min_friction(candidates, known)
    mu = np.where(np.isfinite(mu), mu, np.inf)
    return np.lexsort((np.arange(len(mu)), mu, collided))


def load_evaluation_object(path: str | Path, units: str = "auto"):
    """A mesh file, a URDF (its mass kept in ``metadata["mass"]``) or a grasptune dataset (its
    stored mesh and mass) → ``trimesh.Trimesh`` in metres.

    ``units``: the mesh file's units, as :func:`grasptune.io.mesh.load_object` reads them
    (``"auto"``, ``"m"`` or ``"mm"``); a dataset is in metres and takes only ``"auto"`` or
    ``"m"``.
    """
    path = Path(path)
    if path.suffix.lower() in (".h5", ".hdf5"):
        from grasptune.io.dataset import read_mesh

        if units not in ("auto", "m"):
            raise GrasptuneError(f"{path} is a grasptune dataset, in metres; drop --units {units}")
        return read_mesh(path)
    from grasptune.io.mesh import load_object

    obj = load_object(path, units=units)
    if obj.mass is not None:
        obj.mesh.metadata["mass"] = obj.mass  # a URDF's mass, used without --mass/--density
    return obj.mesh


@dataclass(frozen=True)
class TrialView:
    """The world of one trial before its depth image: what :func:`trial_view` draws.

    Attributes:
        rng: the trial's stream, drawn up to the camera; the render's noise and GPG's samples
            continue it.
        draw: the trial's physics and camera draw
            (:func:`grasptune.learn.variation.evaluation_draw`).
        pose: (4, 4) the settled object's pose, world frame, metres.
        scene: the posed object on the table.
        camera: (4, 4) camera-to-world pose, OpenCV frame.
        sensor: the depth-noise model with the trial's noise scale.
        target: (3,) the point the camera looks at, metres, world frame.
    """

    rng: np.random.Generator
    draw: Any
    pose: np.ndarray
    scene: Any
    camera: np.ndarray
    sensor: Any
    target: np.ndarray

    def camera_record(self) -> dict:
        """The camera as a trial record gives it: ``distance`` to the point it looks at
        (metres) and ``elevation_deg``, the optical axis's angle below the horizontal."""
        axis = self.camera[:3, 2]
        return {
            "distance": float(np.linalg.norm(self.camera[:3, 3] - self.target)),
            "elevation_deg": float(np.degrees(np.arcsin(np.clip(-axis[2], -1.0, 1.0)))),
        }


def trial_view(sim, mesh, config: EvaluateConfig, trial: int, sensor) -> TrialView:
    """Trial ``trial``'s settled pose, camera and sensor, seeded by ``(config.seed, trial)``.

    Args:
        sim: the object's :class:`~grasptune.sim.tabletop.TabletopSim`.
        mesh: the object's mesh, metres, object frame.
        config: the evaluation's settings (seed, physics).
        trial: the trial's number.
        sensor: the nominal depth-noise model.
    """
    from grasptune.learn.variation import evaluation_draw
    from grasptune.sensing.views import table_scene, view_camera

    rng = np.random.default_rng([config.seed, trial])
    draw = evaluation_draw(config.physics, config.seed, trial)
    with sim.physics(draw.physics):
        pose = sim.sample_pose(rng)
    scene = table_scene(mesh.vertices, mesh.faces, pose)
    target = scene.vertices.mean(axis=0) + np.asarray(draw.aim_offset)
    camera = view_camera(target, rng, draw.distance, draw.elevation_deg)
    scaled = replace(sensor, noise_scale=sensor.noise_scale * draw.noise_scale)
    return TrialView(rng, draw, pose, scene, camera, scaled, target)


TrialFn = Callable[[str, int, dict], None]
"""``on_trial(object_name, trial, record)`` after each trial."""


def evaluate_object(
    mesh,
    scorers: dict[str, Scorer],
    config: EvaluateConfig,
    *,
    name: str = "object",
    on_trial: TrialFn | None = None,
    completed: dict[str, list[dict]] | None = None,
) -> dict[str, dict]:
    """Run ``config.trials`` trials of every scorer on one object, paired.

    Every scorer meets the same poses, views, candidates and physics. Per trial, the pick of
    every scorer and the first ``config.ceiling`` candidates of :func:`ceiling_order` are
    executed together in one batch (:func:`grasptune.sim.tabletop.execute_grasps`); a candidate
    two scorers pick is executed once. A scorer's trial succeeds when its pick is held; its
    ``any_success`` also counts the ceiling's candidates it did not pick.

    Args:
        completed: per scorer, the records of trials 0 … k−1 from an interrupted run (the same
            k for every scorer); those trials are not run again. Trial t is seeded by
            ``(seed, t)`` alone, so resuming gives the records an uninterrupted run would.

    Returns:
        scorer name → :func:`summarise` of its records.
    """
    from grasptune.geometry.footprint import resting_span
    from grasptune.geometry.surface import sample_even
    from grasptune.gripper import load_gripper
    from grasptune.plan.cloud import capture_cloud
    from grasptune.plan.planner import view_candidates
    from grasptune.sensing.render import Renderer
    from grasptune.sensing.sensor import get_sensor
    from grasptune.sim.tabletop import TabletopSim

    gripper = load_gripper(config.gripper)
    mass = config.mass
    if mass is None and config.density is None:
        mass = mesh.metadata.get("mass")  # a dataset's recorded mass
    sim = TabletopSim(mesh, gripper, mass=mass, density=config.density)
    surface = sample_even(mesh, TRUTH_SPACING, np.random.default_rng(0)).points
    boxes = gripper.boxes().collision
    sensor = get_sensor("d435")
    centre_of_mass = np.asarray(mesh.center_mass)
    band = min(gripper.pad_length, gripper.pad_width)
    completed = completed or {}
    records: dict[str, list[dict]] = {s: list(completed.get(s, [])) for s in scorers}
    done = {len(r) for r in records.values()}
    if len(done) != 1 or done.pop() > config.trials:
        raise GrasptuneError("the completed trials must be the same first trials for every scorer")
    first = len(next(iter(records.values())))
    seconds = {s: float(sum(r["seconds"] for r in records[s])) for s in scorers}
    for trial in range(first, config.trials):
        started = time.perf_counter()
        view = trial_view(sim, mesh, config, trial, sensor)
        rng, draw, pose, scene = view.rng, view.draw, view.pose, view.scene
        cloud = capture_cloud(scene, view.camera, rng, view.sensor, renderer=Renderer(scene))
        candidates = view_candidates(cloud, gripper, rng, config.num_samples)
        known = KnownObject(mesh, pose, gripper.max_opening, surface, boxes)
        picks: dict[str, tuple[int, float]] = {}
        scoring: dict[str, float] = {}
        further = np.zeros(0, dtype=np.int64)
        outcomes: dict[int, Any] = {}
        if candidates is not None and len(candidates):
            for scorer_name, scorer in scorers.items():
                tick = time.perf_counter()
                scores = np.asarray(scorer(candidates, known), dtype=float)
                best = int(np.argmax(scores))
                picks[scorer_name] = (best, float(scores[best]))
                scoring[scorer_name] = time.perf_counter() - tick
            if config.ceiling:
                further = ceiling_order(candidates, known)[: config.ceiling + len(scorers)]
            chosen = np.unique(np.concatenate([[b for b, _ in picks.values()], further]))
            with sim.physics(draw.physics):
                executed = sim.execute_many(pose, candidates.poses[chosen])
            outcomes = dict(zip(chosen.tolist(), executed))
            _refine_blocks(outcomes, candidates, known)
            if config.ceiling_draws:
                pool = np.union1d(further[: config.ceiling], [b for b, _ in picks.values()])
                rates, best_expected = _hold_rates(
                    sim, pose, candidates, chosen, pool, config, trial
                )
        shared = time.perf_counter() - started - sum(scoring.values())
        span = resting_span(surface, centre_of_mass, pose, band)
        for scorer_name in scorers:
            record: dict[str, Any] = {
                "trial": trial,
                "candidates": 0,
                "physics": draw.to_dict(),
                "camera": view.camera_record(),
                "span_at_centre": span,
                "wider_than_opening": bool(span > gripper.max_opening),
            }
            if scorer_name not in picks:
                record.update(success=False, reason=NO_CANDIDATE, any_success=False, executed=0)
                if config.ceiling_draws:
                    record.update(expected=0.0, best_expected=0.0)
            else:
                best, score = picks[scorer_name]
                outcome = outcomes[best]
                others = [int(i) for i in further if i != best][: config.ceiling]
                record.update(
                    success=bool(outcome.success),
                    reason=outcome.reason,
                    candidates=len(candidates),
                    pick=best,
                    score=score,
                    lift=float(outcome.lift),
                    push=float(outcome.push),
                    executed=1 + len(others),
                    any_success=bool(outcome.success) or any(outcomes[i].success for i in others),
                )
                if outcome.reason == "blocked":
                    record["blocked_by"] = outcome.blocked_by
                if config.ceiling_draws:
                    record.update(expected=rates[best], best_expected=best_expected)
            record["seconds"] = shared / len(scorers) + scoring.get(scorer_name, 0.0)
            seconds[scorer_name] += record["seconds"]
            records[scorer_name].append(record)
            if on_trial is not None:
                on_trial(name, trial, {"scorer": scorer_name, **record})
    summaries = {s: summarise(records[s], seconds[s]) for s in scorers}
    for s in summaries.values():
        s.update(
            ceiling_k=config.ceiling, physics=config.physics, mass=sim.scene.scene.inertia.mass
        )
    return summaries


def _hold_rates(sim, pose, candidates, chosen, pool, config, trial) -> tuple[dict, float]:
    """Candidate index → share of ``config.ceiling_draws`` further physics draws under which it
    held, for the executed candidates ``chosen``; and the best expected rate among ``pool``:
    the candidate of the highest rate over the first half of the draws, measured on the second
    half (chosen and measured on different draws, so the maximum is not biased up)."""
    from grasptune.learn.variation import further_draw

    held = np.zeros((config.ceiling_draws, len(chosen)), dtype=bool)
    for number in range(config.ceiling_draws):
        with sim.physics(further_draw(config.seed, trial, number).physics):
            held[number] = [o.success for o in sim.execute_many(pose, candidates.poses[chosen])]
    column = np.searchsorted(chosen, pool)
    half = config.ceiling_draws // 2
    best = column[int(np.argmax(held[:half, column].mean(axis=0)))]
    rates = held.mean(axis=0)
    return dict(zip(chosen.tolist(), rates.tolist())), float(held[half:, best].mean())


def _refine_blocks(outcomes: dict, candidates: Candidates, known: KnownObject) -> None:
    """Relabel the blocks of ``outcomes`` (candidate index → outcome) that only the convex
    decomposition causes (:func:`grasptune.learn.truth.decomposition_blocks`)."""
    index = list(outcomes)
    artefact = decomposition_blocks(
        [outcomes[i].blocked_by for i in index],
        candidates.poses[index],
        known.surface,
        known.object_pose,
        known.boxes,
    )
    for i in np.asarray(index)[artefact]:
        outcomes[i] = replace(outcomes[i], blocked_by=DECOMPOSITION_BLOCK)


def _counts(records: list[dict]) -> dict:
    """{trials, successes, ceiling_trials, ranking_gap} of trial records."""
    successes = sum(bool(r["success"]) for r in records)
    reachable = sum(bool(r.get("any_success", r["success"])) for r in records)
    return {
        "trials": len(records),
        "successes": int(successes),
        "ceiling_trials": int(reachable),
        "ranking_gap": int(reachable - successes),
    }


def summarise(records: list[dict], seconds: float) -> dict:
    """One scorer's summary of its trial records.

    Returns:
        {trials, successes, success_rate, ci95 (Wilson), ceiling (share of trials where the pick
        or a ceiling candidate held), ceiling_trials, ceiling_ci95, ranking_gap (trials where a
        candidate held but the pick failed), no_success (trials where no executed candidate
        held, including trials without candidates), reasons, blocked_by (block causes of the
        picks), seconds, records}; with ceiling draws also expected_success (the sum over the
        trials of the pick's hold rate, in trials), best_expected (the same for the best
        candidate) and expected_gap (their difference); where the records say how wide the
        object lay (``wider_than_opening``, :mod:`grasptune.geometry.footprint`), also
        wider_than_opening and within_opening, each {trials, successes, ceiling_trials,
        ranking_gap} over the trials whose resting object was, at its centre of mass, wider
        than the gripper opens for every horizontal closing axis, and over the others.
    """
    counts = _counts(records)
    n, successes, reachable = counts["trials"], counts["successes"], counts["ceiling_trials"]
    reasons: dict[str, int] = {}
    blocked_by: dict[str, int] = {}
    for r in records:
        reasons[r["reason"]] = reasons.get(r["reason"], 0) + 1
        if r.get("blocked_by"):
            blocked_by[r["blocked_by"]] = blocked_by.get(r["blocked_by"], 0) + 1
    lo, hi = wilson_interval(successes, n)
    expected = {}
    if records and "expected" in records[0]:
        mean = sum(r["expected"] for r in records)
        best = sum(r["best_expected"] for r in records)
        expected = {"expected_success": mean, "best_expected": best, "expected_gap": best - mean}
    split = {}
    if records and all("wider_than_opening" in r for r in records):
        for key, wide in (("wider_than_opening", True), ("within_opening", False)):
            part = [r for r in records if r["wider_than_opening"] == wide]
            split[key] = _counts(part)
    return {
        **counts,
        "success_rate": successes / n if n else 0.0,
        "ci95": [lo, hi],
        "ceiling": reachable / n if n else 0.0,
        "ceiling_ci95": list(wilson_interval(reachable, n)),
        "no_success": int(n - reachable),
        "reasons": reasons,
        "blocked_by": blocked_by,
        **expected,
        **split,
        "seconds": seconds,
        "records": records,
    }


def evaluate_objects(
    paths: Sequence[str | Path],
    scorers: dict[str, Scorer],
    config: EvaluateConfig,
    *,
    on_trial: TrialFn | None = None,
    units: str = "auto",
) -> dict[str, dict[str, dict]]:
    """Every object file against every scorer: object name (file stem) → scorer → summary.

    ``units``: the mesh files' units (:func:`load_evaluation_object`)."""
    if not paths:
        raise GrasptuneError("no object files given")
    names = [Path(p).stem for p in paths]
    if len(set(names)) != len(names):
        raise GrasptuneError("two object files share a name (file stem); rename one")
    meshes = [load_evaluation_object(p, units) for p in paths]  # bad files fail first
    return {
        name: evaluate_object(mesh, scorers, config, name=name, on_trial=on_trial)
        for name, mesh in zip(names, meshes)
    }
