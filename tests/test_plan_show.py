"""``grasptune plan --show``: the grasps drawn on the camera image (PNG) and the offline 3D page."""

from __future__ import annotations

import re

import numpy as np
import pytest

from grasptune.errors import GrasptuneError
from grasptune.gripper import load_gripper
from grasptune.plan.show import (
    MAX_POINTS,
    NO_GRASP,
    PLOTLY_JS,
    draw_grasps_png,
    grasp_skeletons,
    score_colours,
    write_grasps_html,
)
from grasptune.sensing.camera import Intrinsics, pixel_rays, project

image_module = pytest.importorskip("matplotlib.image")
pytest.importorskip("plotly")

CAMERA = Intrinsics(320, 240, 300.0, 300.0, 159.5, 119.5)
GRIPPER = load_gripper("franka")
WIDTHS = np.array([0.05, 0.03, 0.02])
SCORES = np.array([0.2, 0.9, 0.5])  # rank 1 is grasp 1


def scene_depth(camera: Intrinsics = CAMERA) -> np.ndarray:
    """(H, W) metres: a table plane at 0.6 m, a box top at 0.5 m, a strip of invalid pixels."""
    depth = np.full((camera.height, camera.width), 0.6)
    uu, vv = np.meshgrid(np.arange(camera.width), np.arange(camera.height))
    depth[(np.abs(uu - 160) < 50) & (np.abs(vv - 120) < 40)] = 0.5
    depth[:, :12] = 0.0
    return depth


def along_sight(origin, closing) -> np.ndarray:
    """A grasp at ``origin`` approaching along the camera ray through it, closing about ``closing``.

    Its palm stem lies on that ray, so the palm centre and the crossbar's middle project onto the
    origin's pixel.
    """
    origin = np.asarray(origin, dtype=float)
    x = origin / np.linalg.norm(origin)
    y = np.asarray(closing, dtype=float)
    y = y - x * (y @ x)
    y /= np.linalg.norm(y)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = x, y, np.cross(x, y), origin
    return pose


# Away from the image centre, where the K = 0 image has its note, and from the corner panels.
POSES = np.stack(
    [
        along_sight([-0.09, -0.05, 0.6], [0.0, 1.0, 0.0]),
        along_sight([0.0, 0.11, 0.6], [1.0, 0.0, 0.0]),
        along_sight([0.09, 0.04, 0.5], [1.0, 1.0, 0.0]),
    ]
)


def read_rgb(path) -> np.ndarray:
    """(H, W, 3) float in [0, 1]."""
    return image_module.imread(path)[..., :3]


@pytest.fixture(scope="module")
def drawn(tmp_path_factory):
    """The depth scene drawn with the three grasps and with none."""
    folder = tmp_path_factory.mktemp("png")
    depth = scene_depth()
    with_grasps = draw_grasps_png(
        folder / "grasps.png", depth, CAMERA, POSES, WIDTHS, SCORES, GRIPPER, title="test"
    )
    without = draw_grasps_png(
        folder / "none.png", depth, CAMERA, np.zeros((0, 4, 4)), [], [], GRIPPER, title="test"
    )
    return read_rgb(with_grasps), read_rgb(without)


def test_png_is_the_image_size_and_k0_works(drawn):
    for image in drawn:
        assert image.shape == (CAMERA.height, CAMERA.width, 3)
    _, without = drawn
    # Invalid depth is black, valid depth is coloured.
    assert np.allclose(without[100:140, 2:10], 0.0)
    assert without[200, 100].max() > 0.1


def test_skeletons_are_drawn_where_the_camera_projects_them(drawn):
    with_grasps, without = drawn
    change = np.abs(with_grasps - without).max(axis=2)  # (H, W)
    u, v = project(POSES[:, :3, 3], CAMERA)
    for ui, vi in zip(np.round(u).astype(int), np.round(v).astype(int)):
        window = change[vi - 3 : vi + 4, ui - 3 : ui + 4]
        assert window.max() > 0.3, (ui, vi)
    # Far from every grasp, the note and the panels nothing changed.
    assert change[200:230, 20:60].max() < 1e-6
    assert change[20:60, 20:60].max() < 1e-6


def test_colour_follows_the_score(drawn):
    with_grasps, _ = drawn
    skeletons = grasp_skeletons(POSES, WIDTHS, GRIPPER)  # (3, 7, 3)
    expected = np.array(
        [[int(c[k : k + 2], 16) for k in (1, 3, 5)] for c in score_colours(SCORES, 0.0, 1.0)]
    )
    expected = expected / 255  # (3, 3) the colour of each grasp's score
    for i in range(3):
        # Halfway along the crossbar from a finger base to the palm centre.
        u, v = project((skeletons[i, 1] + skeletons[i, 2]) / 2, CAMERA)
        ui, vi = round(float(u)), round(float(v))
        patch = with_grasps[vi - 1 : vi + 2, ui - 1 : ui + 2].reshape(-1, 1, 3)
        distance = np.abs(patch - expected[None]).max(axis=2)  # (9, 3)
        nearest = distance.min(axis=0)
        # The line's colour is its own score's (thin lines blend with their black outline).
        assert nearest.argmin() == i, (i, nearest)
        if SCORES[i] == SCORES.max():  # rank 1, the thickest line: exactly its colour
            assert nearest[i] < 0.04


def test_colour_image_is_drawn_pixel_for_pixel(tmp_path):
    uu, vv = np.meshgrid(np.arange(CAMERA.width), np.arange(CAMERA.height))
    colour = np.stack([uu % 256, vv % 256, (uu + vv) % 256], axis=-1).astype(np.uint8)
    path = draw_grasps_png(tmp_path / "c.png", colour, CAMERA, POSES, WIDTHS, SCORES, GRIPPER)
    image = read_rgb(path)
    assert image.shape == (CAMERA.height, CAMERA.width, 3)
    assert np.abs(image[200:230, 20:60] - colour[200:230, 20:60] / 255).max() < 1e-6
    grey = np.full((CAMERA.height, CAMERA.width, 3), 128, dtype=np.uint8)
    empty = read_rgb(draw_grasps_png(tmp_path / "k0.png", grey, CAMERA, [], [], [], GRIPPER))
    assert np.abs(empty[110:130, 140:180] - 128 / 255).max() > 0.3  # the note "no grasp found"


def test_points_behind_the_camera_are_not_drawn(tmp_path):
    depth = scene_depth()
    behind = along_sight([0.05, 0.03, 0.5], [1.0, 0.0, 0.0])
    behind[:3, 3] *= -1.0  # the same grasp mirrored behind the camera: it would project there
    poses = np.concatenate([POSES, behind[None]])
    widths, scores = np.append(WIDTHS, 0.04), np.append(SCORES, 0.1)  # rank 4
    with_behind = read_rgb(
        draw_grasps_png(tmp_path / "b.png", depth, CAMERA, poses, widths, scores, GRIPPER)
    )
    visible = read_rgb(
        draw_grasps_png(tmp_path / "v.png", depth, CAMERA, POSES, WIDTHS, SCORES, GRIPPER)
    )
    change = np.abs(with_behind - visible).max(axis=2)
    change[:60, 160:] = 0.0  # the score panel, which marks the fourth score
    assert change.max() < 1e-6


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda a: a.update(image=np.zeros((100, 100))), "does not match the camera"),
        (lambda a: a.update(image=np.zeros((240, 320, 3))), "uint8"),
        (lambda a: a.update(image=np.zeros((240, 320), dtype=np.uint16)), "float metres"),
        (lambda a: a["poses"].__setitem__((1, 0, 3), np.nan), "grasp pose 1 has NaN"),
        (lambda a: a.update(widths=WIDTHS[:2]), "widths must have shape (3,)"),
        (lambda a: a.update(scores=[0.1, np.inf, 0.3]), "grasp 1 has a non-finite score"),
        (lambda a: a.update(poses=POSES[:, :3]), "(K, 4, 4)"),
    ],
)
def test_bad_inputs_raise_one_line_and_write_nothing(tmp_path, change, message):
    args = {"image": scene_depth(), "poses": POSES.copy(), "widths": WIDTHS, "scores": SCORES}
    change(args)
    path = tmp_path / "out.png"
    with pytest.raises(GrasptuneError) as error:
        draw_grasps_png(
            path, args["image"], CAMERA, args["poses"], args["widths"], args["scores"], GRIPPER
        )
    assert message in str(error.value)
    assert "\n" not in str(error.value)
    assert list(tmp_path.iterdir()) == []


def scene_cloud() -> np.ndarray:
    depth = scene_depth()
    return (pixel_rays(CAMERA) * depth[..., None])[depth > 0]  # (N, 3)


def test_html_is_small_offline_and_has_the_grasps(tmp_path):
    plotly_offline = pytest.importorskip("plotly.offline")
    points = scene_cloud()
    assert len(points) > MAX_POINTS
    path = write_grasps_html(tmp_path / "view.html", points, POSES, WIDTHS, SCORES, GRIPPER)
    html = path.read_text(encoding="utf-8")
    assert path.stat().st_size < 1_000_000
    bundle = tmp_path / PLOTLY_JS
    assert bundle.read_text(encoding="utf-8") == plotly_offline.get_plotlyjs()
    assert '<script charset="utf-8" src="plotly.min.js"></script>' in html
    assert not re.search(r"<script[^>]*src=\"https?:", html)  # no CDN
    assert "cdn.plot.ly" not in html
    for rank, i in enumerate(np.argsort(-SCORES), start=1):
        assert f"rank {rank}" in html
        assert f"score {SCORES[i]:.3f}" in html
        assert f"width {WIDTHS[i] * 1000:.1f} mm" in html
    assert f"{MAX_POINTS:,} of {len(points):,} points" in html
    assert "x right, y down, z forward" in html
    assert '"up":{"x":0.0,"y":-1.0,"z":0.0}' in html
    assert "<title>grasptune plan</title>" in html
    # Deterministic: the same input gives the same page.
    again = write_grasps_html(tmp_path / "b" / "v.html", points, POSES, WIDTHS, SCORES, GRIPPER)
    assert again.read_text(encoding="utf-8") == html
    assert (tmp_path / "b" / PLOTLY_JS).is_file()


def test_html_bundle_is_written_once_and_repaired(tmp_path):
    points = scene_cloud()[:500]
    write_grasps_html(tmp_path / "a.html", points, POSES, WIDTHS, SCORES, GRIPPER)
    bundle = tmp_path / PLOTLY_JS
    stamp = bundle.stat().st_mtime_ns
    write_grasps_html(tmp_path / "b.html", points, POSES, WIDTHS, SCORES, GRIPPER)
    assert bundle.stat().st_mtime_ns == stamp  # already there: left as it is
    bundle.write_text("truncated")
    write_grasps_html(tmp_path / "c.html", points, POSES, WIDTHS, SCORES, GRIPPER)
    assert bundle.stat().st_size > 1_000_000
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.html", "b.html", "c.html", PLOTLY_JS]


def test_html_without_grasps_and_bad_inputs(tmp_path):
    points = scene_cloud()
    path = write_grasps_html(tmp_path / "k0.html", points, [], [], [], GRIPPER, title="empty")
    html = path.read_text(encoding="utf-8")
    assert NO_GRASP in html
    assert "rank 1" not in html
    assert "<title>empty</title>" in html
    poses = POSES.copy()
    poses[2, 1, 1] = np.nan
    with pytest.raises(GrasptuneError, match="grasp pose 2 has NaN"):
        write_grasps_html(tmp_path / "bad.html", points, poses, WIDTHS, SCORES, GRIPPER)
    with pytest.raises(GrasptuneError, match=r"shape \(N, 3\)"):
        write_grasps_html(tmp_path / "bad.html", points[:, :2], POSES, WIDTHS, SCORES, GRIPPER)
    assert not (tmp_path / "bad.html").exists()
