"""Statistics of paired grasp trials: Wilson intervals, McNemar's exact test, paired comparison
of two scorers and its pooling over objects."""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from grasptune.errors import GrasptuneError

WILSON_Z = 1.959963984540054
"""Normal quantile of a two-sided 95 % interval."""


def wilson_interval(successes: int, trials: int, z: float = WILSON_Z) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (exactly 0 below no successes and 1
    above all, where the formula's rounding would leave 5e-17 or 0.9999999999999999)."""
    if trials == 0:
        return (0.0, 1.0)
    p = successes / trials
    denominator = 1 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denominator
    half = z * np.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denominator
    low = 0.0 if successes == 0 else max(0.0, float(centre - half))
    high = 1.0 if successes == trials else min(1.0, float(centre + half))
    return (low, high)


def mcnemar_exact(gains: int, losses: int) -> float:
    """Two-sided exact McNemar p-value of paired trials.

    Args:
        gains: trials the second model won and the first lost.
        losses: trials the first model won and the second lost.

    Returns:
        ``P`` of a split at least this uneven among ``gains + losses`` discordant trials when
        either model is equally likely to win each (binomial, p = 1/2); 1 with none.
    """
    from scipy.stats import binomtest

    n = gains + losses
    if n == 0:
        return 1.0
    return float(binomtest(gains, n, 0.5).pvalue)


def paired_comparison(before: Sequence[dict], after: Sequence[dict]) -> dict:
    """Paired comparison of two scorers' records of the same trials (by ``trial``).

    Returns:
        {trials, before, after, gains, losses, p_value (:func:`mcnemar_exact`), regression
        (a loss that is significant at p < 0.05 or larger than 5 points)}.
    """
    a = {r["trial"]: bool(r["success"]) for r in before}
    b = {r["trial"]: bool(r["success"]) for r in after}
    if set(a) != set(b):
        raise GrasptuneError("paired records must cover the same trials")
    gains = sum(b[t] and not a[t] for t in a)
    losses = sum(a[t] and not b[t] for t in a)
    n = len(a)
    p = mcnemar_exact(gains, losses)
    drop = (losses - gains) / n if n else 0.0
    return {
        "trials": n,
        "before": sum(a.values()),
        "after": sum(b.values()),
        "gains": gains,
        "losses": losses,
        "p_value": p,
        "regression": bool(losses > gains and (p < 0.05 or drop > 0.05)),
    }


def pooled_comparison(comparisons: Iterable[dict]) -> dict:
    """Several objects' :func:`paired_comparison` results pooled into one paired test.

    Returns:
        {trials, gains, losses, p_value (:func:`mcnemar_exact` of the summed gains and
        losses)}.
    """
    comparisons = list(comparisons)
    gains = sum(c["gains"] for c in comparisons)
    losses = sum(c["losses"] for c in comparisons)
    return {
        "trials": sum(c["trials"] for c in comparisons),
        "gains": gains,
        "losses": losses,
        "p_value": mcnemar_exact(gains, losses),
    }
