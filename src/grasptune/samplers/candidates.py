"""What both samplers share: the object context and the evaluation of candidate grasps.

A candidate is a first contact c1 (a surface sample, outward normal n1), a closing axis y that
points from c1 into the object, and one or more approaches about y to try. Normals are the mean
surface normal around each point (:mod:`grasptune.geometry.normals`), not one triangle's.
Evaluation, in order of cost:

1. opposite contact: a ray from c1 along y must leave the object at c2 with
   ``min_width <= |c2 - c1| <= max_opening - 2 * clearance``; the grasp point is the contacts'
   midpoint;
2. closing path: along the centre line, nothing may lie between either contact and the outer
   face of its open finger (rays from c2 along +y and from c1 along −y). Otherwise a finger would
   meet another part of the object first (a mug's far wall, a handle) or would start inside it:
   Dex-Net closes its jaws along this line from the open width and takes the first surface each
   meets;
3. force closure at the centre-line contacts: the smallest μ
   (:mod:`grasptune.geometry.force_closure`) must be at most ``max_friction``. With pad contacts
   (the default) this is a cheap pre-filter before the collision test, with the exit triangle's
   own normal: a grasp whose centre line is not force-closed is not tried further, even where
   its pads would be;
   on a reconstruction with an observation record, both contacts must rest on surface a
   camera saw (:meth:`grasptune.reconstruct.observed.ObservedSurface.supports`; counted as
   ``unobserved_contact``, a stage the funnel has only when the check is in play): here for
   centre-line contacts, after step 5 for pad contacts;
4. collision: no surface sample may lie inside the palm or either open finger. The approaches of
   a candidate are tried in the order given and the first collision-free one is kept, as Dex-Net
   does with its approach angles; the method gives one approach per candidate;
5. pad contacts (``contact_model="pads"``): each pad closes over its whole face
   (:mod:`grasptune.geometry.pads`); the grasp's contacts, width and μ become those of the
   points the pads first touch, with each contact's normal the pad's own where the object meets
   the pad's face and the surface's where the pad's rim meets a face leaning against it (these
   are the stored normals), and a grasp is kept only if it is force-closed there at
   ``max_friction`` with the fingers stopping at most ``max_opening - 2 * clearance`` apart
   (``pads_not_force_closed``). With
   ``contact_model="centre-line"`` the centre-line contacts of step 3 are stored, as Dex-Net
   and PointNetGPD do.

Both samplers remove duplicates afterwards with :func:`grasptune.geometry.dedup.deduplicate`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from grasptune.constants import (
    CONTACT_MODELS,
    CONTACT_NORMAL_RADIUS,
    DEXNET_MIN_CONTACT_DISTANCE,
    MAX_LABELLED_FRICTION,
    PAD_CONTACT_DEPTH,
)
from grasptune.errors import GrasptuneError
from grasptune.geometry.collision import collides
from grasptune.geometry.force_closure import min_friction
from grasptune.geometry.normals import (
    NormalCloud,
    neighbourhood_normals,
    normal_cloud,
    rim_normals,
)
from grasptune.geometry.pads import (
    SurfaceTriangles,
    pad_contacts,
    rim_directions,
    surface_triangles,
)
from grasptune.geometry.point_grid import PointGrid, build_grid
from grasptune.geometry.raycast import RayCaster
from grasptune.geometry.rotations import poses_from
from grasptune.geometry.surface import SurfaceSamples, sample_dense, sample_even
from grasptune.gripper import GripperSpec
from grasptune.types import Grasps

if TYPE_CHECKING:
    import trimesh

    from grasptune.reconstruct.observed import ObservedSurface


class CandidateBatch(NamedTuple):
    """Candidates of one batch, plus how many were tried to produce them.

    Attributes:
        first_contacts: (M, 3) c1, metres, object frame.
        first_normals: (M, 3) outward normals at c1.
        closing: (M, 3) unit closing axes y, from c1 into the object.
        approaches: ``approaches(index)`` gives the grasp rotations to try, in order, for the
            candidates at ``index`` (K,): (K, A, 3, 3), all with column 1 = ``closing[index]``.
            Built only for candidates that reach the collision test.
        visit: (M,) int, visiting order.
        tried: candidates this batch stands for, including those a cheap filter already dropped.
        normal_filtered: of ``tried``, how many the normal filter dropped.
    """

    first_contacts: np.ndarray
    first_normals: np.ndarray
    closing: np.ndarray
    approaches: Callable[[np.ndarray], np.ndarray]
    visit: np.ndarray
    tried: int
    normal_filtered: int


#: Funnel stages in the order they remove candidates (keys of ``Funnel.removed``).
STAGES = (
    "normal_filter",
    "no_opposite_contact",
    "closing_blocked",
    "not_force_closed",
    "collision",
    "pads_not_force_closed",
    "duplicates",
)

#: The stage of the observed-surface check (only in funnels of contexts that have one).
UNOBSERVED_STAGE = "unobserved_contact"


@dataclass
class Funnel:
    """How many candidates were tried and how many each stage removed.

    ``distinct`` grasps survived every stage; the first ``kept`` of them (in visiting order) are
    the result, the rest were found beyond the requested number.
    """

    tried: int = 0
    removed: dict[str, int] = field(default_factory=lambda: dict.fromkeys(STAGES, 0))
    distinct: int = 0
    kept: int = 0

    @classmethod
    def for_context(cls, context: SamplerContext) -> Funnel:
        """A funnel with the stages ``context`` applies (``unobserved_contact`` only when it
        checks contacts against observations, right after ``not_force_closed``)."""
        if context.observed is None:
            return cls()
        stages = list(STAGES)
        stages.insert(stages.index("not_force_closed") + 1, UNOBSERVED_STAGE)
        return cls(removed=dict.fromkeys(stages, 0))

    def to_dict(self) -> dict:
        return {
            "tried": self.tried,
            "removed": dict(self.removed),
            "distinct": self.distinct,
            "kept": self.kept,
        }


@dataclass(frozen=True)
class SamplingOptions:
    """Options shared by both samplers (SI units).

    Attributes:
        spacing: surface sample spacing, metres.
        max_friction: grasps that need more friction than this are not kept.
        clearance: gap left between each open finger and its contact, metres.
        min_width: smallest distance between the two contacts, metres (Dex-Net's 2.5 mm).
        dedup_distance: origins closer than this may be duplicates, metres.
        dedup_angle: rotations closer than this (modulo the flip) may be duplicates, radians.
        normal_radius: contact normals are the mean surface normal within this radius, metres;
            0 takes each contact triangle's own normal.
        contact_model: ``"pads"`` (contacts where the pads first touch) or ``"centre-line"``.
        pad_depth: points this close to a pad's first contact form its patch, metres.
    """

    spacing: float = 0.003
    max_friction: float = MAX_LABELLED_FRICTION
    clearance: float = 0.001
    min_width: float = DEXNET_MIN_CONTACT_DISTANCE
    dedup_distance: float = 0.005
    dedup_angle: float = float(np.deg2rad(10.0))
    normal_radius: float = CONTACT_NORMAL_RADIUS
    contact_model: str = "pads"
    pad_depth: float = PAD_CONTACT_DEPTH

    def __post_init__(self) -> None:
        checks = {
            "spacing": self.spacing,
            "max_friction": self.max_friction,
            "min_width": self.min_width,
            "dedup_distance": self.dedup_distance,
            "dedup_angle": self.dedup_angle,
        }
        for key, value in checks.items():
            if not np.isfinite(value) or value <= 0:
                raise GrasptuneError(f"{key} must be a positive number, got {value}")
        for key in ("clearance", "normal_radius", "pad_depth"):
            value = getattr(self, key)
            if not np.isfinite(value) or value < 0:
                raise GrasptuneError(f"{key} must be >= 0, got {value}")
        if self.contact_model not in CONTACT_MODELS:
            raise GrasptuneError(
                f"unknown contact model '{self.contact_model}'; use one of: "
                + ", ".join(CONTACT_MODELS)
            )

    def to_dict(self) -> dict:
        return {
            k: getattr(self, k) if k == "contact_model" else float(getattr(self, k))
            for k in self.__dataclass_fields__
        }


#: The dense cloud (closing regions): one point per mm² on average, metres.
DENSE_SPACING = 0.001


class SamplerContext:
    """An object prepared for sampling: surface samples, their grid, a ray caster, the normal
    cloud, the dense cloud of the closing regions and the triangles the pads close on.

    ``observed`` (a :class:`grasptune.reconstruct.observed.ObservedSurface`, in the mesh's
    frame), when given, makes the evaluation refuse contacts on surface no camera saw.
    """

    def __init__(
        self,
        mesh: trimesh.Trimesh,
        gripper: GripperSpec,
        options: SamplingOptions,
        rng: np.random.Generator,
        observed: ObservedSurface | None = None,
    ):
        thinnest = min(gripper.finger_thickness, gripper.pad_width, gripper.palm_depth)
        if options.spacing > thinnest / 2:
            raise GrasptuneError(
                f"spacing {options.spacing * 1000:.1f} mm is too coarse for gripper "
                f"'{gripper.name}': the collision test needs at most half its thinnest part "
                f"({thinnest * 1000:.1f} mm), so use --spacing "
                f"{thinnest / 2 * 1000:.1f} (mm) or less"
            )
        if gripper.max_opening - 2 * options.clearance <= options.min_width:
            raise GrasptuneError(
                f"gripper '{gripper.name}' opens {gripper.max_opening * 1000:.1f} mm, too little "
                f"for a {options.min_width * 1000:.1f} mm grasp with "
                f"{options.clearance * 1000:.1f} mm clearance per finger"
            )
        self.mesh = mesh
        self.gripper = gripper
        self.options = options
        surface = sample_even(mesh, options.spacing, rng)
        self.normals: NormalCloud | None = None
        if options.normal_radius > 0:
            self.normals = normal_cloud(mesh, options.normal_radius, rng)
            smoothed = neighbourhood_normals(self.normals, surface.points, surface.normals)[0]
            surface = surface._replace(normals=smoothed)
        self.surface: SurfaceSamples = surface
        dense = sample_dense(mesh, DENSE_SPACING, rng)
        self.dense: PointGrid = build_grid(dense.points, 0.005)
        self.triangles: SurfaceTriangles = surface_triangles(mesh)
        cell = max(2.0 * options.spacing, 0.004)
        self.grid: PointGrid = build_grid(self.surface.points, cell)
        self.caster = RayCaster(mesh)
        # Fingers first: they are small and the likeliest to hit, so most tests end early.
        palm, left, right = gripper.boxes().collision
        self.boxes = np.stack([left, right, palm])
        self.max_width = gripper.max_opening - 2 * options.clearance
        self.region_box = gripper.boxes().closing_region
        self.observed = observed

    def surface_normals(self, points: np.ndarray, references: np.ndarray) -> np.ndarray:
        """Normals at (M, 3) surface points: the neighbourhood's, or ``references`` (the
        triangles' normals, (M, 3)) when ``normal_radius`` is 0."""
        if self.normals is None:
            return references
        return neighbourhood_normals(self.normals, points, references)[0]


def evaluate_candidates(context: SamplerContext, batch: CandidateBatch, funnel: Funnel) -> Grasps:
    """Turn a batch's M candidates into at most M grasps, counting each stage's removals.

    Args:
        context: the object and gripper.
        batch: the candidates (see :class:`CandidateBatch`).
        funnel: its ``removed`` counts are updated in place (``tried`` is the caller's).
    """
    options, caster = context.options, context.caster
    first_contacts, first_normals, closing = (
        batch.first_contacts,
        batch.first_normals,
        batch.closing,
    )
    exits = caster.exits(first_contacts, closing)
    ok = exits.found & (exits.distance >= options.min_width) & (exits.distance <= context.max_width)
    funnel.removed["no_opposite_contact"] += int((~ok).sum())
    index = np.flatnonzero(ok)

    # Closing path: from each contact out to its open finger's outer face, along the centre line.
    reach = context.gripper.max_opening / 2 - exits.distance[index] / 2
    reach += context.gripper.finger_thickness
    beyond_second = caster.first_hit(exits.points[index], closing[index])
    beyond_first = caster.first_hit(first_contacts[index], -closing[index])
    blocked = (beyond_second <= reach) | (beyond_first <= reach)
    funnel.removed["closing_blocked"] += int(blocked.sum())
    index = index[~blocked]

    contacts = np.stack([first_contacts[index], exits.points[index]], axis=1)  # (K, 2, 3)
    exit_normals = exits.normals[index]  # the triangles': a pre-filter before the pads' test
    if options.contact_model == "centre-line":
        exit_normals = context.surface_normals(exits.points[index], exit_normals)
    normals = np.stack([first_normals[index], exit_normals], axis=1)
    mu = min_friction(contacts, normals)
    closed = mu <= options.max_friction
    funnel.removed["not_force_closed"] += int((~closed).sum())
    index, contacts, normals, mu = index[closed], contacts[closed], normals[closed], mu[closed]
    if context.observed is not None and options.contact_model == "centre-line" and len(index):
        seen = on_observed_surface(context, contacts, normals, funnel)
        index, contacts, normals, mu = index[seen], contacts[seen], normals[seen], mu[seen]
    origins = contacts.mean(axis=1)

    # The first collision-free approach of each candidate, trying approach a on those still left.
    rotations = batch.approaches(index)  # (K, A, 3, 3)
    chosen = np.full(len(index), -1)
    left = np.arange(len(index))
    for a in range(rotations.shape[1]):
        if len(left) == 0:
            break
        hit = collides(context.grid, rotations[left, a], origins[left], context.boxes)
        chosen[left[~hit]] = a
        left = left[hit]
    funnel.removed["collision"] += len(left)
    free = np.flatnonzero(chosen >= 0)
    grasps = Grasps(
        poses=poses_from(rotations[free, chosen[free]], origins[free]),
        widths=np.linalg.norm(contacts[free, 1] - contacts[free, 0], axis=1),
        contacts=contacts[free],
        normals=normals[free],
        min_friction=mu[free],
        visit=np.asarray(batch.visit)[index[free]].astype(np.int64),
    )
    if options.contact_model == "pads":
        grasps = at_pad_contacts(context, grasps, funnel)
    return grasps


def on_observed_surface(
    context: SamplerContext, contacts: np.ndarray, normals: np.ndarray, funnel: Funnel
) -> np.ndarray:
    """(K,) bool: both of each grasp's contacts (K, 2, 3), with their surface normals (K, 2, 3),
    rest on surface a camera saw; ``funnel`` counts the others as ``unobserved_contact``."""
    seen = context.observed.supports(contacts.reshape(-1, 3), normals.reshape(-1, 3))
    seen = seen.reshape(-1, 2).all(axis=1)
    funnel.removed[UNOBSERVED_STAGE] = funnel.removed.get(UNOBSERVED_STAGE, 0) + int((~seen).sum())
    return seen


def at_pad_contacts(context: SamplerContext, grasps: Grasps, funnel: Funnel) -> Grasps:
    """``grasps`` with the contacts, normals, widths and μ of where their pads first touch,
    keeping those force-closed there at ``max_friction`` with the fingers at most
    ``max_width`` apart (:mod:`grasptune.geometry.pads`) and, on a reconstruction with an
    observation record, with both pad contacts on observed surface; ``funnel`` counts the
    removals."""
    options = context.options
    pads = pad_contacts(
        context.triangles, grasps.rotations, grasps.origins, context.region_box, options.pad_depth
    )
    closing = grasps.rotations[:, :, 1]  # (M, 3)
    # A pad moving along ±y touches surface that faces it: outward normal along ∓y.
    facing = np.stack([-closing, closing], axis=1)  # (M, 2, 3)
    # Inside the pad's face the first point is a tangent point, an edge or a bump pressing on
    # the flat pad: the pad's normal is the contact's; where the pad's rim touches, the
    # surface's (geometry/pads.py). The observed-surface check needs the surface's everywhere.
    wanted = pads.on_rim if context.observed is None else np.ones_like(pads.on_rim)
    surface = facing.copy()
    if context.normals is None:  # each contact triangle's own normal
        surface[wanted] = context.mesh.face_normals[np.maximum(pads.faces[wanted], 0)]
    else:
        # Where a straight side of the rim touches, the normal is also perpendicular to it.
        rims = rim_directions(grasps.rotations, pads)  # (M, 2, 3)
        surface[wanted] = rim_normals(
            context.normals, np.nan_to_num(pads.contacts[wanted]), facing[wanted], rims[wanted]
        )[0]
    normals = np.where(pads.on_rim[..., None], surface, facing)
    mu = min_friction(np.nan_to_num(pads.contacts), normals)
    keep = pads.found & (mu <= options.max_friction) & (pads.widths <= context.max_width)
    funnel.removed["pads_not_force_closed"] += int((~keep).sum())
    if context.observed is not None and keep.any():
        index = np.flatnonzero(keep)
        seen = on_observed_surface(context, pads.contacts[index], surface[index], funnel)
        keep[index[~seen]] = False
    return Grasps(
        poses=grasps.poses[keep],
        widths=pads.widths[keep],
        contacts=pads.contacts[keep],
        normals=normals[keep],
        min_friction=mu[keep],
        visit=grasps.visit[keep],
    )
