"""Do the free-floating simulation's outcomes predict grasping from a table?

``simulate`` tries every dataset grasp on a free object (close with gravity off, then lift and
turn). The fine-tuning labels (:mod:`grasptune.learn.labels`) turn those outcomes into classes,
and the network is then used on a table. This benchmark checks which outcomes carry over.

For each object, ``--trials`` tabletop trials (:mod:`grasptune.evaluation.trials`: random stable
pose, one depth view, GPG candidates) each execute one candidate drawn at random among those
that are collision-free and force-closed at μ ≤ 0.5 on the true mesh, so that what force
closure already knows is held fixed. The candidate, in the object frame, is matched to the
nearest grasp of the object's orientation-sampled dataset (within 1.5 cm and 30°, modulo the
180° flip; cost = distance / 1.5 cm + angle / 30°), and the table shows how often candidates
held on the table, by the outcome of their nearest free-floating trial. It also prints the
median distance from the grasp centre to the centre of mass for tabletop successes and
failures, and the held share by the gravity torque about the closing axis, |((c − o) × m g) · y|
(c the centre of mass, o the grasp centre, y the closing axis; the object's mass at the
tabletop's density): the torque that turns the object between the pads during the lift.

The datasets come from ``benchmarks/results/simulation_work/`` (made when missing: 6,500
orientation-sampled grasps at the default density, simulated with the ``simulate`` defaults, as
``benchmarks/simulation.py`` makes them). Run from the repository root with nothing else
running::

    .venv/bin/python benchmarks/sim_transfer.py
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from record import add_record_options, command_line, record_section, snapshot

REPO_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_OBJECTS = REPO_ROOT.parent / "shared" / "objects"
DEFAULT_OUT = REPO_ROOT / "benchmarks" / "results"
MATCH_DISTANCE = 0.015
"""Largest distance between a candidate's centre and its matched dataset grasp's, metres."""
MATCH_ANGLE = np.deg2rad(30.0)
"""Largest rotation between them, radians (modulo the flip about the approach)."""
GOOD_FRICTION = 0.5
"""Candidates drawn have μ at most this on the true mesh (PointNetGPD's good class)."""
TORQUE_BINS = (
    ("torque < 0.05 N m", 0.0, 0.05),
    ("0.05–0.2 N m", 0.05, 0.2),
    ("≥ 0.2 N m", 0.2, np.inf),
)
"""Ranges of the weight torque about the closing axis, N m (0.2: the table views' rule,
:data:`grasptune.learn.scenes.MAX_GRAVITY_TORQUE`)."""


def dataset(work: Path, objects: Path, name: str, method: str) -> Path:
    """The object's dataset for ``method`` with simulation scores (made when missing)."""
    from grasptune.io.dataset import sim_groups
    from grasptune.pipeline import GenerateConfig, generate
    from grasptune.sim.runner import SimulateConfig, simulate

    path = work / f"{name}_{method}.h5"
    if not path.exists():
        print(f"  generating {path.name}", flush=True)
        generate(objects / f"{name}.obj", path, GenerateConfig(method=method))
    if not sim_groups(path):
        print(f"  simulating {path.name}", flush=True)
        simulate(path, SimulateConfig())
    return path


def share(counts: dict) -> str:
    """``held/candidates (percent)``, or a dash when there were none."""
    n, h = counts["candidates"], counts["held"]
    return f"{h}/{n} ({h / n:.0%})" if n else "–"


class MatchedRandomPick:
    """Scores one random truth-good candidate 1 and records its nearest free-floating outcome."""

    def __init__(
        self,
        poses: np.ndarray,
        failure: np.ndarray,
        centre_of_mass: np.ndarray,
        gripper,
        seed: int,
        mass: float,
        mesh,
    ):
        from scipy.spatial import cKDTree

        from grasptune.geometry.surface import sample_even
        from grasptune.learn.truth import TRUTH_SPACING

        self.poses, self.failure = poses, failure
        self.tree = cKDTree(poses[:, :3, 3])
        self.surface = sample_even(mesh, TRUTH_SPACING, np.random.default_rng(seed)).points
        self.boxes = gripper.boxes().collision
        self.centre_of_mass = centre_of_mass
        self.mass = mass
        self.seed = seed
        self.picks: list[dict] = []

    def __call__(self, candidates, context) -> np.ndarray:
        from grasptune.geometry.rotations import grasp_rotation_distance
        from grasptune.learn.scenes import gravity_torque
        from grasptune.learn.truth import truth_collisions
        from grasptune.plan.scoring import true_min_friction

        rng = np.random.default_rng([self.seed, len(self.picks)])
        pose = context.object_pose
        origins = candidates.poses[:, :3, 3]
        hit = truth_collisions(self.surface, pose, candidates.poses, self.boxes)
        good = np.flatnonzero(~hit & (true_min_friction(candidates, context) <= GOOD_FRICTION))
        scores = np.zeros(len(candidates))
        if len(good) == 0:
            self.picks.append(
                {"nearest": "no_good_candidate", "com_distance": None, "torque": None}
            )
            return scores
        chosen = int(rng.choice(good))
        scores[chosen] = 1.0
        local = np.linalg.inv(pose) @ candidates.poses[chosen]
        distance, index = self.tree.query(local[:3, 3], k=32, distance_upper_bound=MATCH_DISTANCE)
        found = np.isfinite(distance)
        distance, index = distance[found], index[found]
        nearest = "unmatched"
        if len(index):
            angle = grasp_rotation_distance(
                np.repeat(local[None, :3, :3], len(index), axis=0), self.poses[index, :3, :3]
            )
            close = angle < MATCH_ANGLE
            if close.any():
                cost = distance[close] / MATCH_DISTANCE + angle[close] / MATCH_ANGLE
                nearest = int(self.failure[index[close][np.argmin(cost)]])
        com = pose[:3, :3] @ self.centre_of_mass + pose[:3, 3]
        torque = float(gravity_torque(candidates.poses[chosen][None], com, self.mass)[0])
        self.picks.append(
            {
                "nearest": nearest,
                "com_distance": float(np.linalg.norm(origins[chosen] - com)),
                "torque": torque,
            }
        )
        return scores


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--objects", type=Path, default=DEFAULT_OBJECTS)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    parser.add_argument("--names", nargs="*", default=["048_hammer", "061_foam_brick"])
    parser.add_argument("--trials", type=int, default=300)
    parser.add_argument("--seed", type=int, default=7)
    add_record_options(parser, "sim_transfer")
    args = parser.parse_args()
    started = snapshot()

    from grasptune.evaluation.trials import EvaluateConfig, evaluate_object, load_evaluation_object
    from grasptune.io.dataset import read_gripper, read_scores, read_sim
    from grasptune.learn.labels import DISTURBED_FAILURES, LOST_FAILURES
    from grasptune.sim.protocol import DEFAULT_DENSITY
    from grasptune.sim.scene import object_inertia
    from grasptune.types import FAILURE_REASONS

    groups = {
        "near a held grasp": ("held",),
        "near pushed / turned / no_stall": DISTURBED_FAILURES,
        "near escaped / dropped / blocked": LOST_FAILURES,
        "no dataset grasp within 1.5 cm, 30°": ("unmatched",),
    }

    work = args.out / "simulation_work"
    work.mkdir(parents=True, exist_ok=True)
    results: dict = {"trials": args.trials, "seed": args.seed, "objects": {}}
    columns = ["object (mass)", "all trials", *groups, *(label for label, _, _ in TORQUE_BINS)]
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for name in args.names:
        path = dataset(work, args.objects, name, "orientation")
        failure = np.asarray(read_sim(path)["failure"])
        mesh = load_evaluation_object(args.objects / f"{name}.obj")
        inertia = object_inertia(mesh, density=DEFAULT_DENSITY)  # as the tabletop simulation
        pick = MatchedRandomPick(
            read_scores(path)["poses"], failure, inertia.com, read_gripper(path), args.seed,
            inertia.mass, mesh,
        )  # fmt: skip
        config = EvaluateConfig(trials=args.trials, seed=args.seed)
        records = evaluate_object(mesh, {"pick": pick}, config, name=name)["pick"]["records"]
        records = [r for r in records if r["reason"] != "no_candidate"]  # the scorer never ran
        table: dict[str, list[int]] = {}
        distances: dict[str, list[float]] = {"held": [], "failed": []}
        torques, outcomes = [], []
        for record, picked in zip(records, pick.picks):
            nearest = picked["nearest"]
            key = FAILURE_REASONS[nearest] if isinstance(nearest, int) else nearest
            counts = table.setdefault(key, [0, 0])
            counts[0] += 1
            counts[1] += int(record["success"])
            if picked["com_distance"] is not None:
                distances["held" if record["success"] else "failed"].append(picked["com_distance"])
                torques.append(picked["torque"])
                outcomes.append(bool(record["success"]))
        torques, outcomes = np.asarray(torques), np.asarray(outcomes, dtype=bool)
        by_torque = []
        for _, lo, hi in TORQUE_BINS:
            inside = (torques >= lo) & (torques < hi)
            by_torque.append(
                {
                    "lo": lo,
                    "hi": hi,
                    "candidates": int(inside.sum()),
                    "held": int(outcomes[inside].sum()),
                }
            )
        entry = {
            "trials": len(records),
            "held": int(sum(r["success"] for r in records)),
            "by_nearest_outcome": {k: {"candidates": n, "held": h} for k, (n, h) in table.items()},
            "median_com_distance": {
                k: float(np.median(v)) if v else None for k, v in distances.items()
            },
            "mass_kg": inertia.mass,
            "by_torque_nm": by_torque,
        }
        results["objects"][name] = entry
        print(f"{name}: {entry['held']}/{entry['trials']} held", flush=True)
        for key, (n, h) in sorted(table.items(), key=lambda kv: -kv[1][0]):
            print(f"  nearest {key:18s} {n:4d} candidates, {h / n:5.0%} held", flush=True)
        med = entry["median_com_distance"]
        print(
            "  median distance to the centre of mass: held "
            + ", failed ".join(f"{med[k] * 100:.1f} cm" if med[k] else "-" for k in med),
            flush=True,
        )
        print(f"  by gravity torque about the closing axis (mass {inertia.mass:.3f} kg):")
        for (label, _, _), b in zip(TORQUE_BINS, by_torque, strict=True):
            print(f"    {label:>17s}: {share(b)} held", flush=True)
        row = [f"{name} ({inertia.mass * 1000:.0f} g)", f"{entry['held']}/{entry['trials']}"]
        for keys in groups.values():
            found = [table.get(k, [0, 0]) for k in keys]
            row.append(
                share({"candidates": sum(f[0] for f in found), "held": sum(f[1] for f in found)})
            )
        row += [share(b) for b in by_torque]
        lines.append("| " + " | ".join(row) + " |")
    print("\n".join(lines), flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "sim_transfer.json").write_text(json.dumps(results, indent=2))
    (args.out / "sim_transfer.md").write_text("\n".join(lines) + "\n")
    if not args.no_record:
        caption = (
            f"{args.trials} tabletop trials per object (seed {args.seed}); candidates held on the "
            "table, by the nearest dataset grasp's free-floating outcome and by the weight "
            "torque about the closing axis:"
        )
        body = caption + "\n\n" + "\n".join(lines)
        record_section(args.record_as, body, command_line(__file__), snapshot=started)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
