"""What ``grasptune plan --show`` writes: the ranked grasps on the image, and a 3D page.

Two outputs, both of the grasps a planner ranked in one camera view (camera frame: OpenCV, x
right, y down, z forward, metres; :mod:`grasptune.sensing.camera`):

* :func:`draw_grasps_png` — a PNG the size of the camera image (one image pixel per PNG pixel):
  the depth image (a perceptual colormap, invalid pixels black) or the colour image, with each
  grasp's gripper skeleton projected into it, coloured by score, numbered by rank (1 = best),
  rank 1 drawn on top and thicker, and small colourbars of the grasp scores and of the depth.
* :func:`write_grasps_html` — an offline HTML page with the point cloud and the grasps in 3D
  (plotly), opening on the camera's own view. The page does not inline plotly.js (3.5 MB) and
  uses no CDN: it loads ``plotly.min.js`` from its own folder, which is written there once (the
  file plotly calls ``include_plotlyjs="directory"``). Moving the page elsewhere needs the
  ``.js`` moved with it.

A grasp is a 4x4 grasp-to-camera transform (grasp frame: origin at the centre of the closing
region, x the approach from palm to object, y the closing axis, z = x × y) and a width, the
object's width between the pads. It is drawn as
:func:`grasptune.report.view3d.gripper_skeletons` draws it: the palm stem, the crossbar and each
finger where it stops on the object, at (``max_opening`` − width) / 2 from its open pose.

matplotlib and plotly belong to the ``[report]`` extra; without them the functions raise the
usual one-line :class:`~grasptune.extras.MissingExtra`. Both files are written atomically.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from grasptune.errors import GrasptuneError
from grasptune.extras import require
from grasptune.gripper import GripperSpec
from grasptune.io.dataset import atomic_path
from grasptune.report.view3d import SKELETON_POINTS, gripper_skeletons
from grasptune.sensing.camera import Intrinsics, check_rigid, project

PURPOSE = "grasptune plan --show"
"""How a missing-extra error names what needed matplotlib or plotly."""

DEPTH_CMAP = "viridis"
"""Colormap of depth images (perceptually uniform); near is bright, invalid pixels black."""

SCORE_COLOURS = (
    "#0d0887",
    "#46039f",
    "#7201a8",
    "#9a169f",
    "#bc3587",
    "#d6556d",
    "#eb7655",
    "#fa9c3c",
    "#fdc627",
)
"""The colours of the grasp scores, low to high, in the PNG and in the page: matplotlib's
``plasma`` from 0 to 0.88, which stops short of its yellow so that a good grasp stands out on the
bright (near) end of the depth colormap."""

DEPTH_PERCENTILES = (1.0, 99.0)
"""The depth colormap spans these percentiles of the valid depths, so a few outliers (a far
wall, flying pixels) do not wash out the scene."""

MIN_Z = 1e-3
"""Skeleton points nearer than this to the camera plane (metres), or behind it, are not drawn."""

DPI = 100
"""The PNG is drawn at this dpi with a figure of the image's size in pixels / DPI."""

MAX_POINTS = 20_000
"""The page shows at most this many points of the cloud (a seeded random subset)."""

PLOTLY_JS = "plotly.min.js"
"""The plotly.js bundle the page loads from its own folder."""

NO_GRASP = "no grasp found"


def check_grasps(
    poses: np.ndarray, widths: np.ndarray, scores: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The grasps as float arrays (K, 4, 4), (K,), (K,), or a :class:`GrasptuneError`.

    K may be 0 (empty arrays of any shape). Poses must be finite rigid transforms, widths and
    scores finite.
    """
    poses = np.asarray(poses, dtype=float)
    widths = np.asarray(widths, dtype=float)
    scores = np.asarray(scores, dtype=float)
    if poses.size == 0 and widths.size == 0 and scores.size == 0:
        return np.zeros((0, 4, 4)), np.zeros(0), np.zeros(0)
    if poses.ndim != 3 or poses.shape[1:] != (4, 4):
        raise GrasptuneError(f"grasp poses must have shape (K, 4, 4), got {poses.shape}")
    k = len(poses)
    for name, values in (("widths", widths), ("scores", scores)):
        if values.shape != (k,):
            raise GrasptuneError(
                f"grasp {name} must have shape ({k},) for {k} poses, got {values.shape}"
            )
    check_rigid(poses, "grasp pose")
    for name, values in (("width", widths), ("score", scores)):
        bad = np.flatnonzero(~np.isfinite(values))
        if len(bad):
            raise GrasptuneError(f"grasp {bad[0]} has a non-finite {name} ({values[bad[0]]})")
    return poses, widths, scores


def grasp_ranks(scores: np.ndarray) -> np.ndarray:
    """(K,) int: indices of the grasps from the best score to the worst (ties keep input order)."""
    return np.argsort(-np.asarray(scores, dtype=float), kind="stable")


def score_range(scores: np.ndarray) -> tuple[float, float]:
    """The colour range of the scores: [0, 1] when they all lie in it, else their own range."""
    if len(scores) == 0:
        return 0.0, 1.0
    lo, hi = float(scores.min()), float(scores.max())
    if lo >= 0.0 and hi <= 1.0:
        return 0.0, 1.0
    if hi - lo < 1e-12:
        return lo - 0.5, hi + 0.5
    return lo, hi


def grasp_skeletons(poses: np.ndarray, widths: np.ndarray, gripper: GripperSpec) -> np.ndarray:
    """(K, 7, 3) camera frame, metres: each grasp's skeleton with the fingers on the object."""
    if len(poses) == 0:
        return np.zeros((0, SKELETON_POINTS, 3))
    travel = np.clip((gripper.max_opening - widths) / 2, 0.0, gripper.max_opening / 2)
    return gripper_skeletons(poses, np.stack([travel, travel], axis=1), gripper)


def _background(image: np.ndarray, intrinsics: Intrinsics):
    """(H, W, 3) uint8 image to draw on, and the depth range (near, far) of a depth image."""
    image = np.asarray(image)
    size = (intrinsics.height, intrinsics.width)
    if image.shape[:2] != size or image.ndim not in (2, 3):
        raise GrasptuneError(
            f"image of shape {image.shape} does not match the camera's {intrinsics.width} x "
            f"{intrinsics.height} pixels; expected ({size[0]}, {size[1]}) depth or "
            f"({size[0]}, {size[1]}, 3) colour"
        )
    if image.ndim == 3:
        if image.shape[2] != 3 or image.dtype != np.uint8:
            raise GrasptuneError(
                f"a colour image must be (H, W, 3) uint8, got shape {image.shape}, "
                f"dtype {image.dtype}"
            )
        return image, None
    if not np.issubdtype(image.dtype, np.floating):
        raise GrasptuneError(
            f"a depth image must be float metres, got dtype {image.dtype} (for a uint16 "
            "depth in millimetres pass depth * 0.001)"
        )
    mpl = require("matplotlib", PURPOSE)
    depth = image.astype(float)
    valid = np.isfinite(depth) & (depth > 0)
    rgb = np.zeros((*size, 3), dtype=np.uint8)
    if not valid.any():
        return rgb, None
    near, far = (float(p) for p in np.percentile(depth[valid], DEPTH_PERCENTILES))
    far = max(far, near + 1e-3)
    t = np.clip((depth[valid] - near) / (far - near), 0.0, 1.0)
    colours = mpl.colormaps[DEPTH_CMAP](1.0 - t)[:, :3]  # near bright
    rgb[valid] = np.round(colours * 255).astype(np.uint8)
    return rgb, (near, far)


def _colourbar(fig, cmap, lo, hi, rect, label, ticks, marks=(), scale=1.0):
    """A small horizontal colourbar on a white panel at ``rect`` (figure fractions)."""
    patches = require("matplotlib.patches", PURPOSE)
    x, y, w, h = rect
    fw, fh = fig.get_size_inches() * fig.dpi
    pad_x, pad_top, pad_bottom = 6 * scale / fw, 15 * scale / fh, 14 * scale / fh
    fig.add_artist(
        patches.FancyBboxPatch(
            (x - pad_x, y - pad_bottom),
            w + 2 * pad_x,
            h + pad_top + pad_bottom,
            boxstyle="round,pad=0,rounding_size=0.004",
            transform=fig.transFigure,
            facecolor="white",
            edgecolor="#555",
            linewidth=0.5,
            alpha=0.85,
            zorder=5,
        )
    )
    cax = fig.add_axes((x, y, w, h), zorder=6)
    cax.imshow(
        np.linspace(0.0, 1.0, 256)[None, :],
        cmap=cmap,
        aspect="auto",
        extent=(lo, hi, 0.0, 1.0),
        interpolation="bilinear",
    )
    for mark in marks:
        cax.axvline(mark, color="black", linewidth=0.9 * scale)
    cax.set_xlim(lo, hi)
    cax.set_yticks([])
    cax.set_xticks(ticks, [f"{t:.2f}" for t in ticks])
    cax.tick_params(axis="x", labelsize=6.5 * scale, length=2 * scale, pad=1)
    ends = cax.get_xticklabels()
    ends[0].set_horizontalalignment("left")
    ends[-1].set_horizontalalignment("right")
    cax.set_title(label, fontsize=7 * scale, pad=2 * scale)
    for spine in cax.spines.values():
        spine.set_linewidth(0.5)


def draw_grasps_png(
    path: str | Path,
    image: np.ndarray,
    intrinsics: Intrinsics,
    poses: np.ndarray,
    widths: np.ndarray,
    scores: np.ndarray,
    gripper: GripperSpec,
    *,
    title: str | None = None,
) -> Path:
    """Draw the grasps on the camera image and write it as a PNG of the image's size.

    Args:
        path: the PNG to write (atomically).
        image: (H, W) float depth, metres, 0 (or non-finite) where invalid, drawn with a
            perceptual colormap (near bright, invalid black); or (H, W, 3) uint8 colour. H and W
            must be the intrinsics' size.
        intrinsics: the camera the image and the poses belong to.
        poses: (K, 4, 4) float, grasp-to-camera, metres; K may be 0 (the image is then drawn
            with the note "no grasp found").
        widths: (K,) float, metres, the object's width between the pads: each finger is drawn
            where it stops, (``max_opening`` − width) / 2 in from its open pose.
        scores: (K,) float, higher is better; they give the rank (1 = best) and the colour.
        gripper: the gripper whose skeleton is drawn.
        title: text in the top-left corner (none by default).

    Returns:
        The path written. The PNG is W x H pixels, image pixel (u, v) at PNG pixel (u, v): each
        grasp is its gripper skeleton (see :func:`grasp_skeletons`) projected with the camera,
        coloured by score (``plasma``), outlined in black (rank 1 in white, thicker, on top),
        its rank beside the back of the palm; points within :data:`MIN_Z` of the camera plane
        or behind it are left out. Top right: the score colourbar, a black tick per grasp;
        bottom right, for depth: the depth colourbar (metres).
    """
    poses, widths, scores = check_grasps(poses, widths, scores)
    rgb, depth_range = _background(image, intrinsics)
    mpl = require("matplotlib", PURPOSE)
    figure = require("matplotlib.figure", PURPOSE)
    effects = require("matplotlib.patheffects", PURPOSE)

    width_px, height_px = intrinsics.width, intrinsics.height
    scale = float(np.clip(max(width_px, height_px) / 640.0, 0.6, 2.5))
    fig = figure.Figure(figsize=(width_px / DPI, height_px / DPI), dpi=DPI)
    ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
    ax.imshow(rgb, interpolation="nearest")  # pixel centres at integer (u, v)
    ax.set_xlim(-0.5, width_px - 0.5)
    ax.set_ylim(height_px - 0.5, -0.5)
    ax.set_axis_off()

    lo, hi = score_range(scores)
    cmap = mpl.colors.LinearSegmentedColormap.from_list("grasp score", SCORE_COLOURS)
    norm = mpl.colors.Normalize(lo, hi)
    skeletons = grasp_skeletons(poses, widths, gripper)  # (K, 7, 3)
    u, v = project(skeletons, intrinsics)
    hidden = ~(skeletons[..., 2] > MIN_Z)
    u[hidden], v[hidden] = np.nan, np.nan
    order = grasp_ranks(scores)
    base_lw = 1.8 * scale
    for rank in range(len(order), 0, -1):  # the worst first, so rank 1 lies on top
        i = order[rank - 1]
        best = rank == 1
        lw = base_lw * (1.8 if best else 1.0)
        colour = cmap(norm(scores[i]))
        # A black outline inside a white one: the line stands out on any background.
        outline = [
            effects.withStroke(linewidth=lw + (5.0 if best else 3.5) * scale, foreground="white"),
            effects.withStroke(linewidth=lw + 1.6 * scale, foreground="black"),
        ]
        ax.plot(
            u[i],
            v[i],
            color=colour,
            linewidth=lw,
            solid_capstyle="round",
            solid_joinstyle="round",
            path_effects=outline,
            zorder=2 + 2 * (len(order) - rank),
        )
        label = _label_position(u[i], v[i], 14.0 * scale)
        if label is not None:
            ax.text(
                *label,
                str(rank),
                fontsize=(8.5 if best else 7.0) * scale,
                fontweight="bold" if best else "normal",
                color="black" if norm(scores[i]) > 0.65 else "white",
                ha="center",
                va="center",
                clip_on=True,
                bbox={
                    "boxstyle": "round,pad=0.2",
                    "facecolor": colour,
                    "edgecolor": "white" if best else "black",
                    "linewidth": 0.8,
                },
                zorder=3 + 2 * (len(order) - rank),
            )

    bar_w = min(0.3, 170.0 * scale / width_px)
    bar_h = 8.0 * scale / height_px
    margin_x, margin_y = 10.0 * scale / width_px, 10.0 * scale / height_px
    if len(scores):
        _colourbar(
            fig,
            cmap,
            lo,
            hi,
            (1.0 - margin_x - bar_w, 1.0 - margin_y - 15 * scale / height_px - bar_h, bar_w, bar_h),
            f"score (rank 1: {scores[order[0]]:.3f})",
            [lo, hi],
            marks=scores,
            scale=scale,
        )
    else:
        ax.text(
            0.5,
            0.5,
            NO_GRASP,
            transform=ax.transAxes,
            ha="center",
            va="center",
            fontsize=14 * scale,
            color="white",
            bbox={"boxstyle": "round,pad=0.4", "facecolor": "black", "alpha": 0.7},
        )
    if depth_range is not None:
        near, far = depth_range
        _colourbar(
            fig,
            f"{DEPTH_CMAP}_r",
            near,
            far,
            (1.0 - margin_x - bar_w, margin_y + 14 * scale / height_px, bar_w, bar_h),
            "depth (m)",
            [near, far],
            scale=scale,
        )
    if title:
        ax.text(
            6 * scale,
            6 * scale,
            title,
            ha="left",
            va="top",
            fontsize=8 * scale,
            color="black",
            bbox={"boxstyle": "round,pad=0.3", "facecolor": "white", "alpha": 0.85},
            zorder=100,
        )

    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=DPI, metadata={"Software": None})
    return path


def _label_position(u: np.ndarray, v: np.ndarray, offset: float) -> tuple[float, float] | None:
    """Where the rank goes: beyond the back of the palm, away from the crossbar, in pixels."""
    back = np.array([u[3], v[3]])
    centre = np.array([u[2], v[2]])
    if not np.isfinite(back).all():
        return None
    away = back - centre
    if not np.isfinite(away).all() or np.linalg.norm(away) < 3.0:
        # The approach runs along the line of sight: go off the crossbar's side instead.
        bar = np.array([u[6] - u[0], v[6] - v[0]])
        away = np.array([-bar[1], bar[0]]) if np.isfinite(bar).all() else np.zeros(2)
        if np.linalg.norm(away) < 1e-9:
            away = np.array([0.0, -1.0])
    away = away / np.linalg.norm(away)
    return float(back[0] + offset * away[0]), float(back[1] + offset * away[1])


def _sample(points: np.ndarray, limit: int) -> np.ndarray:
    """At most ``limit`` of the points, a seeded random subset in their original order."""
    if len(points) <= limit:
        return points
    keep = np.random.default_rng(0).choice(len(points), size=limit, replace=False)
    return points[np.sort(keep)]


def _symmetric(values: np.ndarray, pad: float) -> list[float]:
    """An axis range centred on 0 (the optical axis) that holds all the values."""
    half = float(np.abs(values).max()) + pad if len(values) else 100.0
    return [-half, half]


def score_colours(scores: np.ndarray, lo: float, hi: float) -> list[str]:
    """The colour of each score in :data:`SCORE_COLOURS` (linear between the stops), as hex."""
    stops = np.array([[int(c[i : i + 2], 16) for i in (1, 3, 5)] for c in SCORE_COLOURS], float)
    t = np.clip((np.asarray(scores, dtype=float) - lo) / (hi - lo), 0.0, 1.0)
    at = np.linspace(0.0, 1.0, len(stops))
    rgb = np.stack([np.interp(t, at, stops[:, j]) for j in range(3)], axis=-1)
    return ["#{:02x}{:02x}{:02x}".format(*row) for row in np.round(rgb).astype(int).tolist()]


def hover_text(rank: int, score: float, width: float) -> str:
    """A grasp's hover text in the page (``width`` in metres)."""
    return f"rank {rank}<br>score {score:.3f}<br>width {width * 1000:.1f} mm"


def write_grasps_html(
    path: str | Path,
    points: np.ndarray,
    poses: np.ndarray,
    widths: np.ndarray,
    scores: np.ndarray,
    gripper: GripperSpec,
    *,
    title: str = "grasptune plan",
) -> Path:
    """Write an offline 3D page of the cloud and the grasps, with ``plotly.min.js`` beside it.

    The page shows the cloud (coloured by depth, near bright) and each grasp's skeleton
    (coloured by score; rank 1 thicker), rank numbers at the back of the palms, and hover text
    with each grasp's rank, score and width in mm. Coordinates are the camera frame in mm (x
    right, y down, z forward), and the view opens looking along +z with -y up, as the camera saw
    the scene (x and y ranges are centred on the optical axis for that).

    The page loads plotly.js from ``plotly.min.js`` in its own folder (no CDN, no internet):
    this function writes that file there (atomically) when it is missing or differs from the
    installed plotly's bundle, so the page is small (a few hundred kB at 20,000 points) and the
    ``.js`` must travel with it.

    Args:
        path: the HTML file to write (atomically).
        points: (N, 3) float, camera frame, metres; non-finite rows are dropped, and at most
            :data:`MAX_POINTS` (a seeded random subset) are shown.
        poses: (K, 4, 4) float, grasp-to-camera, metres; K may be 0.
        widths: (K,) float, metres, the object's width between the pads.
        scores: (K,) float, higher is better.
        gripper: the gripper whose skeleton is drawn.
        title: the page's title and heading.

    Returns:
        The path of the HTML written.
    """
    poses, widths, scores = check_grasps(poses, widths, scores)
    points = np.asarray(points, dtype=float)
    if points.size == 0:
        points = np.zeros((0, 3))
    if points.ndim != 2 or points.shape[1] != 3:
        raise GrasptuneError(f"the point cloud must have shape (N, 3), got {points.shape}")
    go = require("plotly.graph_objects", PURPOSE)
    pio = require("plotly.io", PURPOSE)
    offline = require("plotly.offline", PURPOSE)

    finite = np.isfinite(points).all(axis=1)
    dropped = int((~finite).sum())
    total = int(finite.sum())
    mm = 1000.0
    cloud = _sample(points[finite], MAX_POINTS) * mm
    skeletons = grasp_skeletons(poses, widths, gripper) * mm  # (K, 7, 3)
    order = grasp_ranks(scores)
    lo, hi = score_range(scores)

    traces = []
    if len(cloud):
        near, far = np.percentile(cloud[:, 2], DEPTH_PERCENTILES)
        shade = np.clip((cloud[:, 2] - near) / max(far - near, 1.0), 0.0, 1.0)
        traces.append(
            go.Scatter3d(
                x=cloud[:, 0].astype(np.float32),
                y=cloud[:, 1].astype(np.float32),
                z=cloud[:, 2].astype(np.float32),
                mode="markers",
                name="cloud",
                marker={
                    "size": 1.6,
                    "color": np.round((1.0 - shade) * 255).astype(np.uint8),
                    "colorscale": DEPTH_CMAP.capitalize(),
                    "cmin": 0,
                    "cmax": 255,
                    "showscale": False,
                },
                hoverinfo="skip",
                showlegend=False,
            )
        )

    if len(order):
        lines = {"skeletons": skeletons, "widths": widths, "scores": scores, "lo": lo, "hi": hi}
        if len(order) > 1:
            traces.append(_grasp_lines(go, order[1:], 2, "grasps", 5, True, **lines))
        traces.append(_grasp_lines(go, order[:1], 1, "rank 1", 11, len(order) == 1, **lines))
        backs = skeletons[order, 3]  # (K, 3) the back of each palm
        traces.append(
            go.Scatter3d(
                x=np.round(backs[:, 0], 2).tolist(),
                y=np.round(backs[:, 1], 2).tolist(),
                z=np.round(backs[:, 2], 2).tolist(),
                mode="text",
                text=[f"<b>{rank}</b>" for rank in range(1, len(order) + 1)],
                textfont={"size": 14, "color": score_colours(scores[order], lo, hi)},
                hoverinfo="skip",
                showlegend=False,
            )
        )

    everything = np.concatenate([cloud, skeletons.reshape(-1, 3)])
    pad = 0.05 * float(np.ptp(everything, axis=0).max()) + 1.0 if len(everything) else 1.0
    x_range = _symmetric(everything[:, 0], pad)
    y_range = _symmetric(everything[:, 1], pad)
    z_range = (
        [float(everything[:, 2].min()) - pad, float(everything[:, 2].max()) + pad]
        if len(everything)
        else [0.0, 1000.0]
    )
    spans = np.array([r[1] - r[0] for r in (x_range, y_range, z_range)])
    aspect = spans / spans.max()
    axis = {"showbackground": False, "gridcolor": "#ddd", "zerolinecolor": "#bbb"}
    names = ("x right (mm)", "y down (mm)", "z forward (mm)")
    scene = {
        f"{key}axis": {**axis, "title": {"text": name}, "range": rng}
        for key, name, rng in zip("xyz", names, (x_range, y_range, z_range))
    }
    shown = f"{len(cloud):,} of {total:,} points" if len(cloud) < total else f"{total:,} points"
    notes = [
        "camera frame: x right, y down, z forward (mm); the view opens as the camera saw it",
        shown + (f" ({dropped:,} non-finite dropped)" if dropped else ""),
        f"{len(scores)} grasp{'s' if len(scores) > 1 else ''}, rank 1 thick, coloured by score"
        if len(scores)
        else NO_GRASP,
    ]
    fig = go.Figure(data=traces)
    fig.update_layout(
        title={"text": title, "x": 0.01, "y": 0.985, "yanchor": "top", "font": {"size": 16}},
        scene={
            **scene,
            "aspectmode": "manual",
            "aspectratio": dict(zip("xyz", (float(a) for a in aspect))),
            "camera": {
                "eye": {"x": 0.0, "y": 0.0, "z": -(0.5 * float(aspect[2]) + 1.0)},
                "center": {"x": 0.0, "y": 0.0, "z": 0.0},
                "up": {"x": 0.0, "y": -1.0, "z": 0.0},
                "projection": {"type": "perspective"},
            },
            "dragmode": "orbit",
        },
        annotations=[
            {
                "text": "<br>".join(notes),
                "xref": "paper",
                "yref": "paper",
                "x": 0.0,
                "y": 1.0,
                "xanchor": "left",
                "yanchor": "bottom",
                "align": "left",
                "showarrow": False,
                "font": {"size": 12, "color": "#444"},
            }
        ],
        margin={"l": 0, "r": 0, "t": 100, "b": 0},
        paper_bgcolor="white",
        template="none",
    )
    html = pio.to_html(
        fig,
        include_plotlyjs="directory",
        include_mathjax=False,
        full_html=True,
        div_id="grasptune-plan",
        default_height="100vh",
        config={"displaylogo": False, "responsive": True, "scrollZoom": True},
    )
    charset = '<meta charset="utf-8" />'
    html = html.replace(charset, f"{charset}\n    <title>{_escape(title)}</title>", 1)

    path = Path(path)
    _write_plotly_js(path.parent / PLOTLY_JS, offline.get_plotlyjs())
    with atomic_path(path) as tmp:
        tmp.write_text(html, encoding="utf-8")
    return path


def _grasp_lines(
    go, indices, first_rank, name, width, show_scale, *, skeletons, widths, scores, lo, hi
):
    """One line trace of the skeletons of grasps ``indices`` (ranks from ``first_rank`` on)."""
    x: list[float | None] = []
    y: list[float | None] = []
    z: list[float | None] = []
    colour: list[float] = []
    text: list[str] = []
    for rank, i in enumerate(indices, start=first_rank):
        label = hover_text(rank, scores[i], widths[i])
        points = np.round(skeletons[i], 2)  # (7, 3) mm
        x += [*points[:, 0].tolist(), None]  # None: a gap before the next grasp
        y += [*points[:, 1].tolist(), None]
        z += [*points[:, 2].tolist(), None]
        colour += [round(float(scores[i]), 4)] * (SKELETON_POINTS + 1)
        text += [label] * SKELETON_POINTS + [""]
    line = {
        "width": width,
        "color": colour,
        "colorscale": [[i / (len(SCORE_COLOURS) - 1), c] for i, c in enumerate(SCORE_COLOURS)],
        "cmin": lo,
        "cmax": hi,
        "showscale": show_scale,
    }
    if show_scale:
        line["colorbar"] = {"title": {"text": "score"}, "len": 0.6, "thickness": 14}
    return go.Scatter3d(
        x=x,
        y=y,
        z=z,
        mode="lines",
        name=name,
        line=line,
        text=text,
        hovertemplate="%{text}<extra>" + ("best grasp" if first_rank == 1 else "") + "</extra>",
        connectgaps=False,
        showlegend=False,
    )


def _escape(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def _write_plotly_js(path: Path, bundle: str) -> None:
    """Write plotly.js at ``path`` unless the same bundle is already there."""
    data = bundle.encode("utf-8")
    try:
        if path.stat().st_size == len(data) and path.read_bytes() == data:
            return
    except FileNotFoundError:
        pass
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
