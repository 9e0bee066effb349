"""The interactive 3D view: the object mesh and its grasps as gripper skeletons, coloured by score.

The view is a plotly figure (WebGL) drawn by plotly.js, which the page inlines, so it works
offline. Grasps are not baked into the figure: their skeletons, scores and outcomes are embedded
as JSON, and a small script (:data:`VIEW_SCRIPT`) fills the grasp trace from them with
``Plotly.restyle`` whenever a filter changes (stage, minimum score, which score colours them).

A grasp is drawn as the gripper at first contact, in the object frame: the palm's approach stem
(from the back of the palm to the finger bases), the crossbar between the fingers and each
finger along its centre line to the pad tip, each finger where the closing stage found its first
contact (``finger_travel``), so an off-centre grasp shows as a lopsided hand.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

import numpy as np

from grasptune.extras import require
from grasptune.gripper import GripperSpec
from grasptune.report.data import NOT_SIMULATED, DatasetData

SKELETON_POINTS = 7
"""Points per grasp skeleton: tip 1, base 1, palm centre, palm back, palm centre, base 2, tip 2."""

MAX_MESH_FACES = 8000
"""The object mesh is decimated to about this many faces for the page (quadric decimation)."""

FLAT_SHADING_FACES = 1000
"""Meshes with fewer faces are drawn with flat shading (a box's faces), others smooth."""

TRACE_MESH, TRACE_GRASPS, TRACE_UNSCORED = 0, 1, 2
"""Trace indices in the figure: the object, the coloured grasps, and (grey) the grasps that lack
the score they are coloured by (not simulated, when colouring by the rescored quality)."""


def gripper_skeletons(
    poses: np.ndarray, finger_travel: np.ndarray, gripper: GripperSpec
) -> np.ndarray:
    """(N, 7, 3) float, metres, object frame: the path of each grasp's skeleton.

    Args:
        poses: (N, 4, 4) float, grasp frames in the object frame (x approach, y closing).
        finger_travel: (N, 2) float, metres, how far the −y and +y fingers travel from the open
            pose (at ±W/2) to their first contact; clipped to [0, W/2].
        gripper: the gripper (its boxes give the finger bases, pad tips and palm depth).
    """
    palm, left, right = gripper.boxes().collision  # (2, 3) lo, hi corners each, fingers open
    back, base = palm[:, 0]
    tip = left[1, 0]  # the pad tip (the finger boxes end there)
    d = np.clip(np.asarray(finger_travel, dtype=float), 0.0, gripper.max_opening / 2)  # (N, 2)
    # Centre line of each finger, moved in from the open pose by its travel to first contact.
    y1 = left[:, 1].mean() + d[:, 0]
    y2 = right[:, 1].mean() - d[:, 1]
    local = np.zeros((len(d), SKELETON_POINTS, 3))  # (N, 7, 3), grasp frame
    local[:, :, 0] = [tip, base, base, back, base, base, tip]
    local[:, 0, 1] = local[:, 1, 1] = y1
    local[:, 5, 1] = local[:, 6, 1] = y2
    rotations, origins = poses[:, :3, :3], poses[:, :3, 3]
    return np.einsum("nij,nkj->nki", rotations, local) + origins[:, None, :]


def pick_grasps(dataset: DatasetData, max_grasps: int) -> np.ndarray:
    """Indices of at most ``max_grasps`` grasps to draw, sorted.

    When there are more, they are taken evenly spaced along the order of the grasps' score
    (simulated grasps by rescored quality, then the rest by force-closure quality), so the drawn
    set keeps the score distribution and the share of each outcome.
    """
    n = len(dataset)
    if n <= max_grasps:
        return np.arange(n)
    sim = dataset.sim
    if sim is not None:
        simulated = sim.simulated
        key = np.where(simulated, sim.score, dataset.fc_quality)
        order = np.lexsort((key, ~simulated))  # simulated first, each part by score
    else:
        order = np.argsort(dataset.fc_quality, kind="stable")
    ranks = np.linspace(0, n - 1, max_grasps).round().astype(int)
    return np.sort(order[np.unique(ranks)])


def decimated_mesh(
    vertices: np.ndarray, faces: np.ndarray, max_faces: int = MAX_MESH_FACES
) -> tuple[np.ndarray, np.ndarray, str | None]:
    """The mesh with at most about ``max_faces`` faces, and a note when it was reduced or not."""
    if len(faces) <= max_faces:
        return vertices, faces, None
    import trimesh

    mesh = trimesh.Trimesh(vertices, faces, process=False)
    try:
        small = mesh.simplify_quadric_decimation(face_count=max_faces)
    except (ImportError, ValueError) as exc:  # fast-simplification missing, or it refused
        return vertices, faces, f"mesh shown in full ({len(faces):,} faces; not decimated: {exc})"
    note = f"mesh decimated from {len(faces):,} to {len(small.faces):,} faces for display"
    return np.asarray(small.vertices), np.asarray(small.faces), note


def _finite(values: np.ndarray, digits: int = 4) -> list[float]:
    """Rounded, JSON-ready; a non-finite value (not expected in a dataset) becomes 0."""
    return np.round(np.nan_to_num(values, nan=0.0, posinf=0.0, neginf=0.0), digits).tolist()


def _grasp_trace(name: str, line: dict[str, Any]):
    """An empty line trace of grasp skeletons, which :data:`VIEW_SCRIPT` fills."""
    go = require("plotly.graph_objects", "the report's 3D view")

    return go.Scatter3d(
        x=[],
        y=[],
        z=[],
        mode="lines",
        name=name,
        line=line,
        hovertemplate="%{text}<extra></extra>",
        connectgaps=False,
        showlegend=False,
    )


@dataclass(frozen=True)
class View:
    """What the page embeds for the 3D view.

    Attributes:
        figure: the plotly figure as JSON-ready dict (mesh trace filled, grasp trace empty).
        data: the grasp data the script draws from (JSON-ready).
        drawn: indices of the grasps in ``data`` (into the dataset).
        notes: sentences the page prints under the view (sampling, decimation).
    """

    figure: dict[str, Any]
    data: dict[str, Any]
    drawn: np.ndarray
    notes: tuple[str, ...]


def build_view(dataset: DatasetData, max_grasps: int) -> View:
    """The figure and grasp data of the 3D view of ``dataset`` (which must have its geometry)."""
    go = require("plotly.graph_objects", "the report's 3D view")
    pio = require("plotly.io", "the report's 3D view")

    if dataset.poses is None or dataset.gripper is None or dataset.vertices is None:
        raise ValueError("build_view needs a dataset read with its geometry")
    notes: list[str] = []
    idx = pick_grasps(dataset, max_grasps)
    n = len(dataset)
    if len(idx) < n:
        notes.append(
            f"{len(idx):,} of {n:,} grasps drawn (--max-grasps {max_grasps}), evenly spaced "
            "in score order, so the drawn set keeps the score distribution and outcome shares."
        )
    else:
        notes.append(f"All {n:,} grasps drawn.")
    mm = 1000.0
    skeletons = gripper_skeletons(dataset.poses[idx], dataset.finger_travel[idx], dataset.gripper)
    skeletons = skeletons * mm  # (M, 7, 3), millimetres
    vertices, faces, mesh_note = decimated_mesh(dataset.vertices, dataset.faces)
    if mesh_note:
        notes.append(mesh_note.capitalize() + ".")
    vertices = vertices * mm

    sim = dataset.sim
    stage = (
        sim.failure[idx].astype(int)
        if sim is not None
        else np.full(len(idx), NOT_SIMULATED, dtype=int)
    )
    data = {
        "points_per_grasp": SKELETON_POINTS,
        "index": idx.tolist(),
        "skeleton": np.round(skeletons, 2).reshape(len(idx), -1).tolist(),
        "mu": _finite(dataset.min_friction[idx]),
        "fc": _finite(dataset.fc_quality[idx]),
        "sim": None if sim is None else _finite(sim.score[idx]),
        "stage": stage.tolist(),
        "reasons": list(sim.reasons) if sim is not None else [],
        "sim_name": sim.name if sim is not None else None,
        "trace": TRACE_GRASPS,
        "trace_unscored": TRACE_UNSCORED,
        "total": n,
    }

    everything = np.concatenate([vertices, skeletons.reshape(-1, 3)])
    lo, hi = everything.min(axis=0), everything.max(axis=0)
    pad = 0.05 * float((hi - lo).max()) + 1.0
    lo, hi = lo - pad, hi + pad
    span = hi - lo
    aspect = span / span.max()
    axis = {"showbackground": False, "gridcolor": "#ddd", "zerolinecolor": "#bbb"}
    scene = {
        f"{name}axis": {**axis, "title": {"text": f"{name} (mm)"}, "range": [lo[i], hi[i]]}
        for i, name in enumerate("xyz")
    }
    colour_title = "rescored" if sim is not None else "q_fc"
    fig = go.Figure(
        data=[
            go.Mesh3d(
                x=vertices[:, 0],
                y=vertices[:, 1],
                z=vertices[:, 2],
                i=faces[:, 0],
                j=faces[:, 1],
                k=faces[:, 2],
                color="#b9c2cc",
                opacity=1.0,
                # Facets for a low-poly (CAD) mesh; smooth normals for a scan, whose facets are
                # noise (and whose flat shading speckles in software WebGL).
                flatshading=bool(len(faces) < FLAT_SHADING_FACES),
                lighting={"ambient": 0.6, "diffuse": 0.6, "specular": 0.15, "roughness": 0.6},
                lightposition={"x": 1000, "y": 500, "z": 2000},
                name="object",
                hoverinfo="skip",
                showlegend=False,
            ),
            _grasp_trace(
                "grasps",
                {
                    "width": 4,
                    "color": [],
                    "colorscale": "Viridis",
                    "cmin": 0.0,
                    "cmax": 1.0,
                    "showscale": True,
                    "colorbar": {"title": {"text": colour_title}, "len": 0.75, "thickness": 14},
                },
            ),
            _grasp_trace("not simulated", {"width": 2, "color": "#9aa0a6"}),
        ]
    )
    fig.update_layout(
        scene={
            **scene,
            "aspectmode": "manual",
            "aspectratio": dict(zip("xyz", (float(a) for a in aspect))),
            "camera": {"eye": {"x": 1.15, "y": 1.15, "z": 0.75}},
        },
        margin={"l": 0, "r": 0, "t": 0, "b": 0},
        height=620,
        paper_bgcolor="white",
        uirevision="keep",  # filtering keeps the user's camera
    )
    figure = json.loads(pio.to_json(fig, validate=True))
    figure["layout"].pop("template", None)  # plotly.js's defaults suffice; saves ~10 kB
    return View(figure=figure, data=data, drawn=idx, notes=tuple(notes))


def default_stage(view: View) -> str:
    """The stage the view opens on: the held grasps when any held, else all of them."""
    return "held" if 0 in view.data["stage"] else "all"


def stage_options(view: View) -> list[tuple[str, str]]:
    """(value, label) of the stage filter, with the number of drawn grasps in each."""
    stage = np.asarray(view.data["stage"], dtype=int)
    reasons = view.data["reasons"]
    options = [("all", f"all generated ({len(stage):,})")]
    simulated = stage != NOT_SIMULATED
    if simulated.any():
        options.append(("simulated", f"simulated ({int(simulated.sum()):,})"))
        options.append(("held", f"simulated, held ({int((stage == 0).sum()):,})"))
        options.append(("failed", f"simulated, failed ({int((stage > 0).sum()):,})"))
        for code, reason in enumerate(reasons):
            count = int((stage == code).sum())
            if code > 0 and count:
                options.append((f"reason:{code}", f"  failed: {reason} ({count:,})"))
    if (~simulated).any() and simulated.any():
        options.append(("unsimulated", f"not simulated ({int((~simulated).sum()):,})"))
    return options


VIEW_SCRIPT = r"""
(function () {
  "use strict";
  var D = JSON.parse(document.getElementById("grasp-data").textContent);
  var F = JSON.parse(document.getElementById("view3d-figure").textContent);
  var div = document.getElementById("view3d");
  var stageSel = document.getElementById("f-stage");
  var colourSel = document.getElementById("f-colour");
  var minNum = document.getElementById("f-min");
  var minRange = document.getElementById("f-min-range");
  var shown = document.getElementById("f-shown");
  var K = D.points_per_grasp;

  function keep(i, stage) {
    var s = D.stage[i];
    if (stage === "all") return true;
    if (stage === "simulated") return s >= 0;
    if (stage === "held") return s === 0;
    if (stage === "failed") return s > 0;
    if (stage === "unsimulated") return s < 0;
    if (stage.indexOf("reason:") === 0) return s === parseInt(stage.slice(7), 10);
    return true;
  }

  function label(i) {
    var s = D.stage[i];
    var text = "grasp " + D.index[i] + "<br>μ " + D.mu[i].toFixed(3) +
      " · q_fc " + D.fc[i].toFixed(3);
    if (s >= 0) {
      text += "<br>" + (s === 0 ? "held" : "failed: " + D.reasons[s]) +
        " · rescored " + D.sim[i].toFixed(3);
    } else if (D.sim) {
      text += "<br>not simulated";
    }
    return text;
  }

  function push(a, p, text, score) {
    for (var k = 0; k < K; k++) {
      a.x.push(p[3 * k]); a.y.push(p[3 * k + 1]); a.z.push(p[3 * k + 2]);
      a.c.push(score); a.t.push(text);
    }
    a.x.push(null); a.y.push(null); a.z.push(null); a.c.push(score); a.t.push("");
    a.n++;
  }

  function update() {
    var stage = stageSel.value;
    var bySim = colourSel.value === "sim";
    var min = parseFloat(minNum.value);
    if (!isFinite(min)) min = 0;
    var on = {x: [], y: [], z: [], c: [], t: [], n: 0};
    var grey = {x: [], y: [], z: [], c: [], t: [], n: 0};
    for (var i = 0; i < D.stage.length; i++) {
      if (!keep(i, stage)) continue;
      if (bySim && D.stage[i] < 0) {  // no rescored quality without a simulation: grey
        if (min <= 0) push(grey, D.skeleton[i], label(i), 0);
        continue;
      }
      var score = bySim ? D.sim[i] : D.fc[i];
      if (score >= min) push(on, D.skeleton[i], label(i), score);
    }
    return Plotly.restyle(div, {
      x: [on.x, grey.x], y: [on.y, grey.y], z: [on.z, grey.z], text: [on.t, grey.t]
    }, [D.trace, D.trace_unscored]).then(function () {
      return Plotly.restyle(div, {
        "line.color": [on.c],
        "line.colorbar.title.text": bySim ? "rescored" : "q_fc"
      }, [D.trace]);
    }).then(function () {
      var n = on.n + grey.n;
      div.setAttribute("data-drawn", String(n));
      div.setAttribute("data-coloured", String(on.n));
      shown.textContent = n + " of " + D.stage.length + " drawn grasps shown" +
        (grey.n ? " (" + grey.n + " not simulated, grey)" : "") + "; " + D.total +
        " in the dataset";
    });
  }

  var pending = false;  // dragging the slider redraws at most once per frame
  function fromNumber() { minRange.value = minNum.value; update(); }
  function fromRange() {
    minNum.value = minRange.value;
    if (pending) return;
    pending = true;
    requestAnimationFrame(function () { pending = false; update(); });
  }
  stageSel.addEventListener("change", update);
  colourSel.addEventListener("change", update);
  minNum.addEventListener("input", fromNumber);
  minRange.addEventListener("input", fromRange);
  Plotly.newPlot(div, F.data, F.layout, {
    responsive: true, displaylogo: false, scrollZoom: true
  }).then(update).then(function () { div.setAttribute("data-ready", "1"); });
})();
"""
