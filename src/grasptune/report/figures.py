"""The report's static figures, drawn with matplotlib (no pyplot, no display) and inlined as SVG.

Each function takes the :class:`~grasptune.report.data.RunData` (or parts of it) and returns a
:class:`Figure` (SVG text and a caption), or None when the run has nothing to draw yet. Text stays
text in the SVG (``svg.fonttype: none``) and dense scatters are rasterised, so the figures stay
small; every figure gets its own id salt so that several can sit in one page.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from typing import Any

import numpy as np
from matplotlib import rc_context
from matplotlib.figure import Figure as MplFigure

from grasptune.constants import POINTNETGPD_FRICTION_SWEEP
from grasptune.report.data import (
    RunData,
    funnel_stages,
    generation_seconds,
    method_funnels,
    methods,
)

METHOD_COLOUR, BASELINE_COLOUR = "#1f77b4", "#ff7f0e"
HELD_COLOUR, FAILED_COLOUR = "#2ca02c", "#d62728"

#: Seconds per grasp of the seed paper's time table (Hu & Chen, "Enhancing Grasping Performance of
#: Novel Objects through an Improved Fine-Tuning Process", table of annotation times on one PC;
#: ``../shared/REFERENCES.md``): the method 1.2 s (10,000 grasps), PointNetGPD 7.2 s (6,500).
PAPER_SECONDS_PER_GRASP = {"paper: the method": 1.2, "paper: PointNetGPD": 7.2}

GENERATE_STEPS = ("load", "surface", "sample", "closing_regions", "write")
"""Steps of ``generate`` whose timings the dataset stores (``/grasps`` attrs ``timings``)."""


@dataclass(frozen=True)
class Figure:
    """One figure of the page: ``svg`` (an ``<svg>`` element) and a one-paragraph caption."""

    key: str
    svg: str
    caption: str


def _svg(fig: MplFigure, key: str) -> str:
    buffer = io.StringIO()
    with rc_context({"svg.fonttype": "none", "svg.hashsalt": f"grasptune-{key}"}):
        fig.savefig(buffer, format="svg", bbox_inches="tight", metadata={"Date": None})
    text = buffer.getvalue()
    return text[text.index("<svg") :]  # drop the XML prolog and doctype: it sits inside HTML


def _new(width: float, height: float, rows: int = 1, cols: int = 1):
    fig = MplFigure(figsize=(width, height), dpi=100, layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False)
    for ax in axes.flat:
        ax.spines[["top", "right"]].set_visible(False)
    return fig, axes


def score_figure(run: RunData) -> Figure | None:
    """μ histogram, force-closure quality against the rescored quality, outcome counts."""
    ds = run.dataset
    if ds is None or len(ds) == 0:
        return None
    sim = ds.sim
    fig, axes = _new(11.0, 7.0, 2, 2)
    (ax_mu, ax_q), (ax_scatter, ax_out) = axes

    bins = np.linspace(0.0, float(POINTNETGPD_FRICTION_SWEEP.max()), 41)
    ax_mu.hist(ds.min_friction, bins=bins, color=METHOD_COLOUR, alpha=0.75, label="orientation")
    if run.baseline is not None and len(run.baseline):
        ax_mu.hist(
            run.baseline.min_friction,
            bins=bins,
            histtype="step",
            lw=1.8,
            color=BASELINE_COLOUR,
            label="antipodal baseline",
        )
    for level in POINTNETGPD_FRICTION_SWEEP:
        ax_mu.axvline(level, color="#999", lw=0.6, ls=":")
    ax_mu.set(xlabel="minimal friction coefficient μ of force closure", ylabel="grasps")
    ax_mu.set_title("force closure: μ (dotted: PointNetGPD sweep)", fontsize=10)
    ax_mu.legend(frameon=False, fontsize=8)

    qbins = np.linspace(0.0, 1.0, 26)
    if sim is not None and sim.simulated.any():
        simulated = sim.simulated
        held = simulated & sim.held
        ax_q.hist(
            ds.fc_quality[simulated],
            bins=qbins,
            color="#888",
            alpha=0.55,
            label=f"force closure q_fc, simulated ({int(simulated.sum())})",
        )
        ax_q.hist(
            sim.score[held],
            bins=qbins,
            histtype="step",
            lw=2,
            color=HELD_COLOUR,
            label=f"rescored, held ({int(held.sum())})",
        )
        failed = int((simulated & ~sim.held).sum())
        ax_q.set_xlabel(f"quality ({failed} failed trials score 0, not drawn)")
        ax_q.set_title(f"force closure vs rescored ({sim.name})", fontsize=10)

        colours = np.where(sim.held[simulated], HELD_COLOUR, FAILED_COLOUR)
        ax_scatter.scatter(
            ds.fc_quality[simulated],
            sim.score[simulated],
            s=6,
            c=colours,
            alpha=0.6,
            lw=0,
            rasterized=True,
        )
        ax_scatter.plot([0, 1], [0, 1], color="#999", lw=0.8, ls="--")
        ax_scatter.set(xlim=(0, 1), ylim=(-0.03, 1), xlabel="force-closure quality q_fc = 1 − μ/2")
        ax_scatter.set_ylabel("rescored quality")
        ax_scatter.set_title("per grasp (green held, red failed)", fontsize=10)

        counts = sim.outcome_counts()
        names = list(counts)
        values = [counts[k] for k in names]
        bar_colours = [HELD_COLOUR if k == "held" else FAILED_COLOUR for k in names]
        ax_out.barh(names[::-1], values[::-1], color=bar_colours[::-1])
        for y, v in enumerate(values[::-1]):
            ax_out.text(v, y, f" {v}", va="center", fontsize=8)
        ax_out.set_xlabel("simulated grasps")
        ax_out.set_title(f"outcomes of {int(simulated.sum())} trials", fontsize=10)
    else:
        ax_q.hist(ds.fc_quality, bins=qbins, color="#888", alpha=0.7, label="force closure q_fc")
        ax_q.set_title("force-closure quality (no simulation yet)", fontsize=10)
        for ax in (ax_scatter, ax_out):
            ax.axis("off")
            ax.text(0.5, 0.5, "no simulation yet", ha="center", va="center", color="#777")
        ax_q.set_xlabel("quality")
    ax_q.set(ylabel="grasps", xlim=(0, 1))
    ax_q.legend(frameon=False, fontsize=8, loc="upper right")
    caption = (
        "Force-closure μ is the smallest friction coefficient at which the two contacts are "
        "force-closed; q_fc = 1 − μ/2 is its quality in [0, 1]. The rescored quality multiplies "
        "q_fc by the closing-asymmetry weight and by how little the object moved in simulation; "
        "a failed trial scores 0."
    )
    return Figure("scores", _svg(fig, "scores"), caption)


def funnel_figure(run: RunData) -> Figure | None:
    """Candidates left after each filter of generation, for the method and the baseline."""
    funnels = method_funnels(run)
    if not funnels:
        return None
    fig, axes = _new(5.2 * len(funnels), 3.6, 1, len(funnels))
    colours = (METHOD_COLOUR, BASELINE_COLOUR)
    for ax, (label, funnel), colour in zip(axes.flat, funnels, colours):
        steps = funnel_stages(funnel)
        names = [s for s, _ in steps][::-1]
        values = [max(v, 0) for _, v in steps][::-1]
        ax.barh(names, values, color=colour, alpha=0.85)
        for y, v in enumerate(values):
            ax.text(v, y, f" {v:,}", va="center", fontsize=8)
        ax.set_xscale("symlog", linthresh=10)
        ax.set_xlim(0, max(values) * 4 if values else 1)
        ax.set_xlabel("candidates (log scale)")
        ax.set_title(label, fontsize=10)
    caption = (
        "Candidate grasps left after each filter of the generate stage (tried candidates, "
        "then each filter in the order the sampler applies them, distinct after removing "
        "duplicates, and kept: the requested number)."
    )
    return Figure("funnel", _svg(fig, "funnel"), caption)


def timings_figure(run: RunData) -> Figure | None:
    """Wall time per stage, generate's steps per method, and seconds per grasp vs the paper."""
    stages = run.stages
    per_method = generation_seconds(run)
    steps = {
        m.key: m.dataset.info["timings"]["generate"] for m in methods(run) if m.dataset is not None
    }
    if not stages and not per_method:
        return None
    fig, axes = _new(13.0, 3.6, 1, 3)
    ax_stage, ax_steps, ax_rate = axes.flat

    if stages:
        names = list(stages)[::-1]
        values = [_seconds(stages[k].get("wall_s")) for k in names]
        skipped = [stages[k].get("status") == "skipped" for k in names]
        bars = ax_stage.barh(names, values, color="#4c72b0")
        for bar, skip in zip(bars, skipped):
            if skip:
                bar.set_hatch("///")
                bar.set_alpha(0.45)
        for y, v in enumerate(values):
            ax_stage.text(v, y, f" {v:.1f} s", va="center", fontsize=8)
        ax_stage.set_xlim(0, max([*values, 1e-3]) * 1.3)
        ax_stage.set_xlabel("wall time (s); hatched: skipped, time of the run that made it")
    else:
        ax_stage.axis("off")
        ax_stage.text(0.5, 0.5, "no stage timings yet", ha="center", va="center", color="#777")
    ax_stage.set_title("run stages", fontsize=10)

    if steps:
        names = list(steps)[::-1]  # the orientation method on top
        left = np.zeros(len(names))
        palette = ["#8c8c8c", "#b07aa1", "#4c72b0", "#59a14f", "#edc948", "#e15759"]
        keys = [k for k in GENERATE_STEPS if any(k in steps[m] for m in names)]
        for colour, key in zip(palette, keys):
            values = np.array([float(steps[m].get(key, 0.0)) for m in names])
            ax_steps.barh(names, values, left=left, color=colour, label=key)
            left += values
        ax_steps.legend(
            frameon=False, fontsize=7, ncols=3, loc="upper center", bbox_to_anchor=(0.5, -0.25)
        )
        ax_steps.set_xlabel("seconds")
    else:
        ax_steps.axis("off")
    ax_steps.set_title("generate, by step", fontsize=10)

    labels, values, colours = [], [], []
    for name, (seconds, n) in per_method.items():
        labels.append(f"{name} ({n:,})")
        values.append(seconds / n)
        colours.append(METHOD_COLOUR if name == "orientation" else BASELINE_COLOUR)
    if values:
        ax_rate.barh(labels[::-1], values[::-1], color=colours[::-1])
        for y, v in enumerate(values[::-1]):
            ax_rate.text(v, y, f" {v * 1000:.2f} ms", va="center", fontsize=8)
    refs = PAPER_SECONDS_PER_GRASP
    for (label, seconds), style in zip(refs.items(), ("--", ":")):
        ax_rate.axvline(seconds, color="#444", ls=style, lw=1.2)
        ax_rate.text(
            seconds,
            1.0,
            f"{label}\n{seconds:g} s",
            transform=ax_rate.get_xaxis_transform(),
            ha="right",
            va="top",
            fontsize=7,
            rotation=90,
        )
    ax_rate.set_xscale("log")
    lowest = min(values + list(refs.values()))
    ax_rate.set_xlim(lowest / 5, max(refs.values()) * 3)
    ax_rate.set_xlabel("generation seconds per grasp (log scale)")
    ax_rate.set_title("per grasp, against the antipodal baseline", fontsize=10)
    caption = (
        "Wall time of each stage of the run; the generate stage's steps for the orientation "
        "method and the antipodal baseline (same grasp count); and generation seconds per grasp "
        "on this machine, with the seed paper's reported times as reference lines (Hu & Chen, "
        "time table: the method 1.2 s per grasp for 10,000 grasps, PointNetGPD 7.2 s for 6,500, "
        "on their PC, for their whole annotation)."
    )
    return Figure("timings", _svg(fig, "timings"), caption)


def _seconds(value: Any) -> float:
    try:
        return max(float(value), 0.0)
    except (TypeError, ValueError):
        return 0.0


def training_figure(run: RunData) -> Figure | None:
    """Fine-tuning loss and validation accuracy per epoch, from ``summary["training"]``."""
    history = (run.summary.get("training") or {}).get("history") or []
    records = [r for r in history if isinstance(r, dict) and "train_loss" in r]
    if not records:
        return None
    epochs = [r.get("epoch", i + 1) for i, r in enumerate(records)]
    fig, axes = _new(9.0, 3.0, 1, 2)
    ax_loss, ax_acc = axes.flat
    ax_loss.plot(epochs, [r["train_loss"] for r in records], "o-", label="train")
    for name, style in (("val", "s--"), ("replay_val", "^:")):
        values = [(r.get(name) or {}).get("loss") for r in records]
        if any(v is not None for v in values):
            ax_loss.plot(epochs, values, style, label=name)
        accuracy = [(r.get(name) or {}).get("balanced_accuracy") for r in records]
        if any(v is not None for v in accuracy):
            ax_acc.plot(epochs, accuracy, style, label=f"{name} balanced accuracy")
    ax_loss.set(xlabel="epoch", ylabel="loss")
    ax_loss.legend(frameon=False, fontsize=8)
    ax_acc.set(xlabel="epoch", ylim=(0, 1))
    if ax_acc.lines:
        ax_acc.legend(frameon=False, fontsize=8)
    caption = "Fine-tuning: loss per epoch (train, validation, replayed base data) and accuracy."
    return Figure("training", _svg(fig, "training"), caption)
