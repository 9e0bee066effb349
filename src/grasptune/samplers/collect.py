"""Run a sampler's candidates until enough distinct grasps are found.

Both samplers are *candidate sources*: ``source.batch(start, size)`` returns the candidates
``start .. start + size`` of the source's visiting order. :func:`collect` asks for batches whose
size follows the yield measured so far, so neither method evaluates many more candidates than
it needs: a fair basis for comparing their speed.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple, Protocol

import numpy as np

from grasptune.geometry.dedup import deduplicate
from grasptune.samplers.candidates import (
    CandidateBatch,
    Funnel,
    SamplerContext,
    evaluate_candidates,
)
from grasptune.types import Grasps

#: First batch: this many candidates per requested grasp; later batches follow the yield.
FIRST_BATCH_PER_GRASP = 2
#: Batches never exceed this many candidates (bounds the temporary memory, ~100 MB).
MAX_BATCH = 1 << 19
#: Later batches aim this much above the estimated need, so that one more batch usually suffices.
HEADROOM = 1.15
#: Default budget of candidates per object for either method (about 10-20 s on 2 cores).
MAX_CANDIDATES = 10_000_000
#: A source whose last this-many candidates added (almost) no distinct grasp is given up.
GIVE_UP_AFTER = 2_000_000


class CandidateSource(Protocol):
    """A sampler's candidates in its visiting order."""

    #: Candidates the source can give in all (its full sweep).
    capacity: int

    def batch(self, start: int, size: int) -> CandidateBatch:
        """Candidates ``start .. start + size`` (``size`` is rounded to the source's unit)."""
        ...


class SamplerResult(NamedTuple):
    """Distinct grasps in visiting order, and the funnel that led to them."""

    grasps: Grasps
    funnel: Funnel
    exhausted: bool
    """True when the target was not reached: every candidate, or the budget, was spent."""


ProgressFn = Callable[[int, int], None]


def collect(
    context: SamplerContext,
    source: CandidateSource,
    target: int,
    progress: ProgressFn | None = None,
    max_candidates: int = MAX_CANDIDATES,
) -> SamplerResult:
    """Evaluate batches until ``target`` distinct grasps are found, then keep the first ``target``.

    Duplicates are removed after every batch over the grasps kept so far and the new ones,
    keeping the better of each group (a kept grasp stays unless a later, better one duplicates
    it, so which of two duplicates survives can depend on the batch boundaries). The kept grasps
    are the first ``target`` in visiting order, so that a prefix of a well spread visiting order
    gives a well spread set. At most ``min(source.capacity, max_candidates)`` candidates are
    tried, and none more once ``GIVE_UP_AFTER`` candidates in a row have added (almost) no
    distinct grasp.
    """
    funnel = Funnel.for_context(context)
    distinct = Grasps.empty()
    history = [(0, 0)]  # (candidates tried, distinct grasps) after each batch
    size = min(max(FIRST_BATCH_PER_GRASP * target, 4096), MAX_BATCH)
    budget = min(source.capacity, max_candidates)
    while funnel.tried < budget:
        batch = source.batch(funnel.tried, min(size, budget - funnel.tried))
        funnel.tried += batch.tried
        funnel.removed["normal_filter"] += batch.normal_filtered
        grasps = evaluate_candidates(context, batch, funnel)
        # Kept grasps are pairwise distinct, so merging one batch at a time keeps the neighbour
        # search small even on an object where nearly everything is a duplicate.
        distinct = _distinct(Grasps.concatenate([distinct, grasps]), context.options)
        history.append((funnel.tried, len(distinct)))
        if progress:
            progress(min(len(distinct), target), target)
        if len(distinct) >= target or _stalled(history, target):
            break
        grasps_per_candidate = max(len(distinct), 1) / funnel.tried
        size = math.ceil(HEADROOM * (target - len(distinct)) / grasps_per_candidate)
        size = min(max(size, 1024), MAX_BATCH)
    exhausted = len(distinct) < target
    kept = distinct.take(np.argsort(distinct.visit, kind="stable")[:target])
    survived = funnel.tried - sum(funnel.removed.values())
    funnel.removed["duplicates"] = survived - len(distinct)
    funnel.distinct = len(distinct)
    funnel.kept = len(kept)
    if progress:
        progress(len(kept), target)
    return SamplerResult(kept, funnel, exhausted)


def _stalled(history: list[tuple[int, int]], target: int) -> bool:
    """Whether the last ``GIVE_UP_AFTER`` candidates added (almost) no distinct grasp.

    "Almost": fewer than 0.5 % of the target (at least one), so that an object which admits only
    a few hundred grasps does not spend the whole budget finding the last ones.
    """
    tried, found = history[-1]
    earlier = [n for t, n in history if t <= tried - GIVE_UP_AFTER]
    return bool(earlier) and found - earlier[-1] < max(1, target // 200)


def _distinct(grasps: Grasps, options) -> Grasps:
    keep = deduplicate(
        grasps.rotations,
        grasps.origins,
        grasps.min_friction,
        options.dedup_distance,
        options.dedup_angle,
    )
    return grasps.take(keep)
