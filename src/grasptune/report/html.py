"""The report page: one self-contained HTML file (inline CSS, SVG figures, plotly.js, data).

Nothing on the page is fetched: plotly.js is inlined, the figures are inline SVG and the grasp
data sits in ``<script type="application/json">`` blocks, so the file works opened from disk,
offline. It is written to a temporary file beside the target and renamed into place.
"""

from __future__ import annotations

import html
import json
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from grasptune import __version__
from grasptune.console import failure_counts, summary_notes
from grasptune.defaults import REPORT_MAX_GRASPS as DEFAULT_MAX_GRASPS
from grasptune.errors import GrasptuneError
from grasptune.report.data import (
    RunData,
    funnel_stages,
    generation_seconds,
    load_run,
    method_funnels,
)
from grasptune.workflow.layout import STAGES

CSS = """
body { font: 14px/1.45 system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; color: #222;
       margin: 0 auto; max-width: 1200px; padding: 0 24px 48px; }
header { border-bottom: 2px solid #1f77b4; margin-bottom: 12px; }
h1 { font-size: 26px; margin: 18px 0 2px; }
h2 { font-size: 19px; margin: 28px 0 8px; border-bottom: 1px solid #ddd; padding-bottom: 3px; }
h3 { font-size: 15px; margin: 16px 0 6px; }
.sub { color: #555; margin: 0 0 10px; }
nav a { margin-right: 14px; color: #1f77b4; text-decoration: none; }
.missing { background: #fff8e1; border: 1px solid #f0d78c; padding: 6px 14px; border-radius: 4px; }
.missing ul { margin: 4px 0; padding-left: 18px; }
.cards { display: flex; flex-wrap: wrap; gap: 12px; }
.card { border: 1px solid #ddd; border-radius: 6px; padding: 10px 14px; min-width: 170px; }
.card .v { font-size: 22px; font-weight: 600; }
.card .l { color: #555; font-size: 12px; }
table { border-collapse: collapse; margin: 6px 0; }
th, td { border-bottom: 1px solid #e3e3e3; padding: 4px 10px; text-align: right; }
th:first-child, td:first-child { text-align: left; }
th { background: #f5f7fa; }
td.l, th.l { text-align: left; }
figure { margin: 8px 0 18px; }
figure svg { max-width: 100%; height: auto; }
figcaption { color: #555; font-size: 12.5px; max-width: 900px; }
.controls { display: flex; flex-wrap: wrap; gap: 18px; align-items: center; margin: 6px 0; }
.controls label { font-size: 13px; }
#view3d { border: 1px solid #ddd; border-radius: 4px; height: 620px; }
.note { color: #555; font-size: 12.5px; margin: 4px 0; }
dl.settings { display: grid; grid-template-columns: max-content 1fr; gap: 2px 14px; margin: 4px 0; }
dl.settings dt { color: #555; }
dl.settings dd { margin: 0; font-family: ui-monospace, monospace; font-size: 12.5px;
                 word-break: break-word; }
"""


def write_report(
    run_dir: str | Path, out: str | Path | None = None, max_grasps: int = DEFAULT_MAX_GRASPS
) -> Path:
    """Read the run folder, render its report and write it atomically; returns the path."""
    from grasptune.io.dataset import atomic_path
    from grasptune.io.paths import check_output_path

    if isinstance(max_grasps, bool) or not isinstance(max_grasps, int) or max_grasps < 1:
        raise GrasptuneError(f"--max-grasps must be a whole number of at least 1, not {max_grasps}")
    run = load_run(run_dir)
    out = run.report_path if out is None else Path(out)
    if out.is_dir():
        raise GrasptuneError(f"{out} is a folder; give the report's file name (e.g. report.html)")
    check_output_path(out, overwrite=True)  # before rendering, not after
    page = render_report(run, max_grasps)
    try:
        with atomic_path(out) as tmp:
            tmp.write_text(page, encoding="utf-8")
    except OSError as exc:
        raise GrasptuneError(f"cannot write {out}: {exc.strerror or exc}") from None
    return out


def render_report(run: RunData, max_grasps: int = DEFAULT_MAX_GRASPS) -> str:
    """The whole page as one string."""
    from grasptune.extras import require
    from grasptune.report.view3d import VIEW_SCRIPT, build_view

    get_plotlyjs = require("plotly.offline", "the report").get_plotlyjs

    ds = run.dataset
    view = build_view(ds, max_grasps) if ds is not None and len(ds) else None
    figures, figure_note = _figures(run)
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>grasptune report: {_e(run.name)}</title>",
        f"<style>{CSS}</style></head><body>",
        _header(run),
        _missing(run, figure_note),
        _headline(run),
        _evaluation(run),
        _view_section(run, view),
        _figure_section("scores", "Score distributions", figures.get("scores"), _no_dataset(ds)),
        _figure_section("funnel", "Filter funnel", figures.get("funnel"), "No funnel yet.")
        + _funnel_table(run),
        _figure_section("timings", "Timings", figures.get("timings"), "No timings yet.")
        + _stage_table(run),
    ]
    if "training" in figures:
        parts.append(_figure_section("training", "Fine-tuning", figures["training"], ""))
    parts.append(_settings(run))
    if view is not None:
        parts += [
            f"<script>{get_plotlyjs()}</script>",
            f'<script type="application/json" id="view3d-figure">{_json(view.figure)}</script>',
            f'<script type="application/json" id="grasp-data">{_json(view.data)}</script>',
            f"<script>{VIEW_SCRIPT}</script>",
        ]
    parts.append("</body></html>\n")
    return "\n".join(parts)


def _e(value: Any) -> str:
    return html.escape(str(value), quote=True)


def _json(data: Any) -> str:
    """JSON safe inside a ``<script>`` element (no ``<``, ``>`` or ``&`` in the text)."""
    text = json.dumps(data, separators=(",", ":"), allow_nan=False)
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def _pct(rate: float | None) -> str:
    return "–" if rate is None else f"{100 * float(rate):.1f} %"


def _ci(ci: Any) -> str:
    if not isinstance(ci, list | tuple) or len(ci) != 2:
        return "–"
    return f"[{100 * float(ci[0]):.1f}, {100 * float(ci[1]):.1f}] %"


def _no_dataset(ds) -> str:
    return "No grasp dataset yet." if ds is None else "No grasps in the dataset."


def _header(run: RunData) -> str:
    s = run.summary
    ds = run.dataset
    bits = [f"gripper {_e(s.get('gripper') or (ds.info['gripper'] if ds else '?'))}"]
    if ds is not None:
        bits.append(f"{_e(ds.info['method'])} method, seed {_e(ds.info['seed'])}")
        extents = ds.info["object_details"]["extents_m"]
        bits.append("extents " + " × ".join(f"{1000 * e:.0f}" for e in extents) + " mm")
    source = (s.get("input") or {}).get("path")
    if source:
        bits.append(f"input {_e(source)}")
    made = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    links = [
        ("headline", "Summary"),
        ("evaluation", "Evaluation"),
        ("view", "3D view"),
        ("scores", "Scores"),
        ("funnel", "Funnel"),
        ("timings", "Timings"),
        ("settings", "Settings"),
    ]
    nav = "".join(f'<a href="#{k}">{t}</a>' for k, t in links)
    return (
        f"<header><h1>grasptune report: {_e(run.name)}</h1>"
        f'<p class="sub">{" · ".join(bits)}</p>'
        f'<p class="sub">run folder {_e(run.root)} · report made {made} by grasptune '
        f"{_e(__version__)}</p><nav>{nav}</nav></header>"
    )


def _figures(run: RunData) -> tuple[dict[str, Any], str | None]:
    """The static figures by key, or none and a note when matplotlib is not installed."""
    try:
        import grasptune.report.figures as f
    except ImportError as exc:  # matplotlib is a dev extra so far
        return {}, f"No static figures: they need matplotlib ({exc}; pip install matplotlib)."
    made = (
        f.score_figure(run),
        f.funnel_figure(run),
        f.timings_figure(run),
        f.training_figure(run),
    )
    return {fig.key: fig for fig in made if fig is not None}, None


def _missing(run: RunData, extra: str | None = None) -> str:
    notes = [*run.missing, *([extra] if extra else [])]
    if not notes:
        return ""
    items = "".join(f"<li>{_e(m)}</li>" for m in notes)
    return (
        f'<section class="missing" id="missing"><b>Not in this run yet</b><ul>{items}</ul>'
        "</section>"
    )


def _card(value: str, label: str) -> str:
    return f'<div class="card"><div class="v">{value}</div><div class="l">{label}</div></div>'


def held_rate(run: RunData) -> tuple[int, int] | None:
    """(held, simulated trials) from the summary, else from the dataset's simulation."""
    sim = run.summary.get("sim") or {}
    if isinstance(sim.get("held"), int) and isinstance(sim.get("trials"), int) and sim["trials"]:
        return sim["held"], sim["trials"]
    if run.dataset is not None and run.dataset.sim is not None:
        simulated = run.dataset.sim.simulated
        if simulated.any():
            return int(run.dataset.sim.held[simulated].sum()), int(simulated.sum())
    return None


def _headline(run: RunData) -> str:
    from grasptune.evaluation.statistics import wilson_interval

    s = run.summary
    n = s.get("num_grasps") or (len(run.dataset) if run.dataset else None)
    cards = [_card("–" if n is None else f"{n:,}", "grasps generated")]
    held = held_rate(run)
    if held is not None:
        k, trials = held
        ci = _ci(wilson_interval(k, trials))
        cards.append(
            _card(_pct(k / trials), f"held in simulation: {k:,} of {trials:,}; 95 % CI {ci}")
        )
    else:
        cards.append(_card("–", "held in simulation (not simulated yet)"))
    ev = run.evaluation
    if ev is not None:
        b, a = ev["before"], ev["after"]
        cards.append(
            _card(
                f"{_pct(b.get('success_rate'))} → {_pct(a.get('success_rate'))}",
                f"grasp success before → after fine-tuning; 95 % CI {_ci(b.get('ci95'))} → "
                f"{_ci(a.get('ci95'))}; {_e(b.get('trials'))} paired trials",
            )
        )
    else:
        cards.append(_card("–", "success before → after (no evaluation yet)"))
    seconds = generation_seconds(run)
    if "orientation" in seconds:
        t, count = seconds["orientation"]
        label = f"generation per grasp ({t:.2f} s for {count:,})"
        if "antipodal" in seconds:
            tb, nb = seconds["antipodal"]
            label += f"; antipodal baseline {1000 * tb / nb:.2f} ms"
        cards.append(_card(f"{1000 * t / count:.2f} ms", label))
    if s.get("wall_s") is not None:
        statuses = [info.get("status") for name, info in run.stages.items() if name != "report"]
        ran, reused = statuses.count("ran"), statuses.count("skipped")
        cards.append(
            _card(
                f"{float(s['wall_s']):.0f} s",
                f"this invocation of run up to the report: {ran} stage(s) ran"
                + (f", {reused} up to date" if reused else ""),
            )
        )
    return (
        f'<section id="headline"><h2>Summary</h2><div class="cards">{"".join(cards)}</div>'
        "</section>"
    )


def _reasons(reasons: Any) -> str:
    if not isinstance(reasons, dict):
        return "–"
    return ", ".join(f"{_e(k)} {v}" for k, v in failure_counts(reasons)) or "none"


def _ceiling(r: dict) -> str:
    if not r.get("ceiling_k"):
        return "–"
    return f"{_e(r.get('ceiling_trials', '–'))} / {_e(r.get('trials', '–'))}"


def _evaluation(run: RunData) -> str:
    title = '<section id="evaluation"><h2>Evaluation: grasp success in simulation</h2>'
    ev = run.evaluation
    if ev is None:
        return title + "<p>No evaluation yet: the evaluate stage has not run.</p></section>"
    files = run.summary.get("files") or {}
    base = ev.get("base_model") or files.get("base_model") or "base model"
    tuned = files.get("model") or "fine-tuned model"
    rows = []
    for label, model in (("before", base), ("after", tuned)):
        r = ev[label]
        seconds = r.get("seconds")
        gap = r.get("ranking_gap") if r.get("ceiling_k") else None
        rows.append(
            f'<tr><td>{label}</td><td class="l">{_e(Path(str(model)).name)}</td>'
            f"<td>{_e(r.get('successes', '–'))} / {_e(r.get('trials', '–'))}</td>"
            f"<td>{_pct(r.get('success_rate'))}</td><td>{_ci(r.get('ci95'))}</td>"
            f"<td>{_ceiling(r)}</td><td>{'–' if gap is None else _e(gap)}</td>"
            f"<td>{'–' if seconds is None else f'{float(seconds):.1f}'}</td>"
            f'<td class="l">{_reasons(r.get("reasons"))}</td></tr>'
        )
    b, a = ev["before"].get("success_rate"), ev["after"].get("success_rate")
    change = (
        ""
        if b is None or a is None
        else f"<p>Change: {100 * (float(a) - float(b)):+.1f} percentage points over the same "
        f"{_e(ev.get('trials', ev['before'].get('trials')))} paired trials (seed "
        f"{_e(ev.get('seed', '–'))}: each trial places the object and the camera the same way "
        f"for both models), under {_e(ev.get('physics', 'nominal'))} physics.</p>"
    )
    paired = ev.get("paired")
    if paired:
        change += (
            f"<p>Paired: fine-tuning won {_e(paired['gains'])} trials and lost "
            f"{_e(paired['losses'])} (McNemar exact p = {float(paired['p_value']):.2g}).</p>"
        )
    k = ev["before"].get("ceiling_k")
    if k:
        change += (
            f"<p>Ceiling: a trial counts when the pick or one of {_e(k)} further candidates "
            "(those force closure on the true mesh ranks best) held; the ranking gap counts "
            "the trials where one held but the pick failed.</p>"
        )
    for label in ("before", "after"):
        for note in summary_notes(ev[label]):
            change += f"<p>{label.capitalize()}: {_e(note)}.</p>"
    return (
        title + '<table><tr><th>model</th><th class="l">file</th><th>successes / trials</th>'
        "<th>rate</th><th>95 % CI (Wilson)</th><th>ceiling</th><th>ranking gap</th>"
        "<th>time (s)</th>"
        '<th class="l">failure reasons</th></tr>'
        + "".join(rows)
        + "</table>"
        + change
        + "</section>"
    )


def _view_section(run: RunData, view) -> str:
    head = '<section id="view"><h2>3D view: the object and its grasps</h2>'
    if view is None:
        return head + f"<p>{_no_dataset(run.dataset)} No 3D view.</p></section>"
    from grasptune.report.view3d import default_stage, stage_options

    default = default_stage(view)
    options = "".join(
        f'<option value="{_e(v)}"{" selected" if v == default else ""}>{_e(t)}</option>'
        for v, t in stage_options(view)
    )
    has_sim = view.data["sim"] is not None
    colour = ""
    if has_sim:
        colour += '<option value="sim" selected>rescored quality (simulation)</option>'
    colour += '<option value="fc">force-closure quality q_fc = 1 − μ/2</option>'
    notes = list(view.notes)
    notes.append(
        "Each grasp is drawn as the gripper at first contact: the palm's approach stem, the bar "
        "between the finger bases and the two fingers to the pad tips, coloured by the chosen "
        "score. Drag to rotate, scroll to zoom, hover a grasp for its scores."
    )
    if has_sim:
        notes.append(
            "Coloured by rescored quality, grasps not simulated are grey (and hidden by a "
            "minimum score above 0); failed trials score 0."
        )
    note_html = "".join(f'<p class="note">{_e(n)}</p>' for n in notes)
    return (
        head
        + '<div class="controls">'
        + f'<label>stage <select id="f-stage">{options}</select></label>'
        + f'<label>colour by <select id="f-colour">{colour}</select></label>'
        + '<label>minimum score <input id="f-min" type="number" min="0" max="1" step="0.01" '
        'value="0" style="width:5em"></label>'
        + '<input id="f-min-range" type="range" min="0" max="1" step="0.01" value="0" '
        'aria-label="minimum score">'
        + '<span id="f-shown" class="note"></span></div>'
        + '<div id="view3d"></div>'
        + note_html
        + "</section>"
    )


def _figure_section(key: str, title: str, figure, empty: str) -> str:
    head = f'<section id="{key}"><h2>{_e(title)}</h2>'
    if figure is None:
        return head + f"<p>{_e(empty)}</p></section>"
    return (
        head
        + f'<figure class="mpl" id="fig-{key}">{figure.svg}'
        + f"<figcaption>{_e(figure.caption)}</figcaption></figure></section>"
    )


def _funnel_table(run: RunData) -> str:
    funnels = method_funnels(run)
    if not funnels:
        return ""
    stages = [dict(funnel_stages(f)) for _, f in funnels]
    names: list[str] = []
    for st in stages:
        names += [k for k in st if k not in names]
    head = "".join(f"<th>{_e(label)}</th>" for label, _ in funnels)
    rows = "".join(
        f"<tr><td>{_e(name)}</td>"
        + "".join(f"<td>{st[name]:,}</td>" if name in st else "<td>–</td>" for st in stages)
        + "</tr>"
        for name in names
    )
    return f"<h3>Candidates left</h3><table><tr><th>step</th>{head}</tr>{rows}</table>"


def _stage_table(run: RunData) -> str:
    stages = run.stages
    if not stages:
        return ""
    rows = []
    for name, info in stages.items():
        extra = {k: v for k, v in info.items() if k not in ("wall_s", "status")}
        seconds = info.get("wall_s")
        shown = f"{seconds:.2f}" if isinstance(seconds, int | float) else _e(seconds or "–")
        rows.append(
            f"<tr><td>{_e(name)}</td><td>{_e(info.get('status', '–'))}</td>"
            f"<td>{shown}</td>"
            f'<td class="l">{_e(_compact(extra)) if extra else ""}</td></tr>'
        )
    skip = {"report"}  # this page
    if (run.summary.get("input") or {}).get("kind") != "captures":
        skip.add("reconstruct")  # only for a capture folder
    not_run = [k for k in STAGES if k not in stages and k not in skip]
    tail = f'<p class="note">Not run yet: {_e(", ".join(not_run))}.</p>' if not_run else ""
    return (
        "<h3>Stages</h3><table><tr><th>stage</th><th>status</th><th>wall time (s)</th>"
        f'<th class="l">details</th></tr>{"".join(rows)}</table>{tail}'
    )


def _compact(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, dict | list):
        return json.dumps(value, separators=(", ", ": "), default=str)
    return str(value)


def _dl(title: str, items: dict[str, Any]) -> str:
    rows = "".join(
        f"<dt>{_e(k)}</dt><dd>{_e(_compact(v))}</dd>" for k, v in items.items() if v is not None
    )
    return f"<h3>{_e(title)}</h3><dl class='settings'>{rows}</dl>" if rows else ""


def _settings(run: RunData) -> str:
    s = run.summary
    ds = run.dataset
    out = ['<section id="settings"><h2>Settings</h2>']
    out.append(
        _dl(
            "Run",
            {
                "object": s.get("object"),
                "input": s.get("input"),
                "gripper": s.get("gripper"),
                "summary version": s.get("summary_version"),
                "files": s.get("files"),
                "wall time of this invocation (s)": s.get("wall_s"),
            },
        )
    )
    if isinstance(s.get("settings"), dict):  # not in summary version 1; shown when present
        out.append(_dl("Run settings", s["settings"]))
    if ds is not None:
        if ds.gripper is not None:
            out.append(_dl(f"Gripper: {ds.gripper.name}", ds.gripper.to_dict()))
        config = dict(ds.info["config"])
        out.append(_dl("Generate (orientation method)", config))
        details = ds.info["object_details"]
        out.append(_dl("Object", {**details, "dataset": str(ds.path.name)}))
        if ds.sim is not None:
            attrs = ds.sim.attrs
            keep = ("protocol", "mass", "density", "friction", "com", "engine", "score_formula")
            out.append(
                _dl(f"Simulation: {ds.sim.name}", {k: attrs.get(k) for k in keep if k in attrs})
            )
    if run.baseline is not None:
        out.append(_dl("Baseline (antipodal method)", dict(run.baseline.info["config"])))
    training = s.get("training") or {}
    if training:
        out.append(_dl("Fine-tuning", {k: v for k, v in training.items() if k != "history"}))
    ev = s.get("evaluation") or {}
    if ev:
        out.append(_dl("Evaluation", {k: v for k, v in ev.items() if k not in ("before", "after")}))
    out.append("</section>")
    return "".join(out)


def file_size_mb(path: Path) -> float:
    """Size of a file in MB (10⁶ bytes), for messages."""
    return round(Path(path).stat().st_size / 1e6, 2)
