"""The run report: reading a run folder, the page it makes, and that page in a real browser.

The fixture is a small real run folder: a box's dataset (200 grasps, the first 80 simulated), its
antipodal baseline and a ``summary.json`` that follows ``grasptune.workflow.layout``. The
fine-tuning history and the evaluation numbers in that summary are FIXTURE VALUES (made up but
consistent: successes / trials = rate, Wilson intervals around it), since training and evaluating
take minutes; everything else is measured.
"""

from __future__ import annotations

import json
import os
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import trimesh
import typer
from typer.testing import CliRunner

from grasptune.errors import GrasptuneError
from grasptune.evaluation.statistics import wilson_interval
from grasptune.gripper import load_gripper
from grasptune.report import write_report
from grasptune.report.data import NOT_SIMULATED, DatasetData, SimData, load_run
from grasptune.report.view3d import SKELETON_POINTS, gripper_skeletons, pick_grasps

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

NUM_GRASPS, SIMULATED = 200, 80


def _evaluation(
    successes: int, trials: int, failures: dict[str, int], blocked_by: dict[str, int] | None = None
) -> dict:
    """An evaluation summary as ``evaluation.trials`` writes it (FIXTURE VALUES)."""
    assert successes + sum(failures.values()) == trials
    return {
        "trials": trials,
        "successes": successes,
        "success_rate": successes / trials,
        "ci95": list(wilson_interval(successes, trials)),
        "reasons": {"held": successes, **failures},
        "blocked_by": blocked_by or {},
        "seconds": 1.5 * trials,
    }


def write_summary(root: Path, name: str, *, simulated=True, baseline=True, evaluated=True) -> dict:
    """A ``summary.json`` of the layout's schema, from the datasets in ``root``."""
    from grasptune.io.dataset import summary

    info = summary(root / f"{name}.h5")
    base = summary(root / f"{name}_antipodal.h5") if baseline else None
    sim = info.get("sim") if simulated else None
    stages = {"generate": {"wall_s": info["wall_s"]["generate"], "status": "ran"}}
    if base:
        stages["baseline"] = {"wall_s": base["wall_s"]["generate"], "status": "ran"}
    if sim:
        stages["simulate"] = {"wall_s": sim["wall_s"], "status": "ran"}
    data = {
        "summary_version": 1,
        "object": name,
        "input": {
            "path": f"{name}.obj",
            "kind": "mesh",
            "sha256": info["object_details"]["sha256"],
        },
        "gripper": "franka",
        "files": {
            "dataset": f"{name}.h5",
            "baseline": f"{name}_antipodal.h5" if baseline else None,
            "model": f"{name}.pt",
            "base_model": "/opt/grasptune/models/base.pt",
            "evaluation": "evaluation.json",
            "mesh": None,
            "report": "report.html",
        },
        "stages": stages,
        "num_grasps": info["num_grasps"],
        "funnel": info["funnel"],
        "baseline": None
        if base is None
        else {
            "num_grasps": base["num_grasps"],
            "wall_s": base["wall_s"]["generate"],
            "sample_s": base["timings"]["generate"]["sample"],
            "funnel": base["funnel"],
        },
        "generate": {
            "wall_s": info["wall_s"]["generate"],
            "sample_s": info["timings"]["generate"]["sample"],
        },
        "sim": None
        if sim is None
        else {
            "group": sim["protocol"],
            "trials": sim["trials"],
            "held": sim["held"],
            "outcomes": sim["outcomes"],
        },
        "held_rate": None if sim is None else sim["held_rate"],
        "training": None,
        "evaluation": None,
        "success_before": None,
        "success_after": None,
        "wall_s": 12.0,
    }
    if evaluated:  # FIXTURE VALUES: fine-tuning and evaluation are not run by this test
        stages["finetune"] = {"wall_s": 40.0, "status": "ran"}
        stages["evaluate"] = {"wall_s": 90.0, "status": "ran"}
        data["training"] = {
            "epochs": 3,
            "wall_s": 40.0,
            "history": [
                {
                    "epoch": e,
                    "train_loss": 0.7 - 0.1 * e,
                    "seconds": 13.0,
                    "val": {"loss": 0.72 - 0.08 * e, "accuracy": 0.6, "balanced_accuracy": 0.6},
                }
                for e in (1, 2, 3)
            ],
        }
        before = _evaluation(12, 30, {"dropped": 10, "no_candidate": 8})
        after = _evaluation(
            21, 30, {"dropped": 4, "no_candidate": 3, "blocked": 2}, {"table_pregrasp": 2}
        )
        data["evaluation"] = {
            "trials": 30,
            "seed": 0,
            "base_model": "/opt/grasptune/models/base.pt",
            "before": before,
            "after": after,
        }
        data["success_before"] = before["success_rate"]
        data["success_after"] = after["success_rate"]
    (root / "summary.json").write_text(json.dumps(data, indent=1))
    return data


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    """A run folder: box dataset (first 80 simulated), antipodal baseline, summary.json."""
    from grasptune.pipeline import GenerateConfig, generate
    from grasptune.sim.runner import SimulateConfig, simulate

    root = tmp_path_factory.mktemp("runs") / "box"
    root.mkdir()
    box = trimesh.creation.box(extents=(0.04, 0.06, 0.10))
    box.apply_translation((0.03, -0.02, 0.05))
    box.export(root / "box.obj")
    generate(root / "box.obj", root / "box.h5", GenerateConfig(num_grasps=NUM_GRASPS))
    shutil.copyfile(root / "box.h5", root / "unsimulated.h5")
    config = GenerateConfig(num_grasps=NUM_GRASPS, method="antipodal")
    generate(root / "box.obj", root / "box_antipodal.h5", config)
    simulate(root / "box.h5", SimulateConfig(workers=1, limit=SIMULATED, chunk_trials=SIMULATED))
    write_summary(root, "box")
    return root


@pytest.fixture(scope="module")
def report(run_dir, tmp_path_factory) -> Path:
    """The fixture run's report, at most 150 grasps drawn."""
    return write_report(run_dir, tmp_path_factory.mktemp("report") / "report.html", 150)


def embedded(page: str, element_id: str):
    """The JSON the page embeds in ``<script type="application/json" id=element_id>``."""
    match = re.search(rf'<script type="application/json" id="{element_id}">(.*?)</script>', page)
    assert match, element_id
    return json.loads(match.group(1))


# ---- reading a run folder ------------------------------------------------------------------------


def test_load_run_reads_summary_dataset_simulation_and_baseline(run_dir):
    run = load_run(run_dir)
    assert run.name == "box" and run.missing == ()
    ds = run.dataset
    assert len(ds) == NUM_GRASPS and ds.poses.shape == (NUM_GRASPS, 4, 4)
    assert ds.vertices.shape[1] == 3 and ds.faces.shape[1] == 3
    assert ds.gripper.name == "franka"
    np.testing.assert_allclose(ds.fc_quality, np.clip(1 - ds.min_friction / 2, 0, 1))
    sim = ds.sim
    assert sim.name == run.summary["sim"]["group"]
    assert int(sim.simulated.sum()) == SIMULATED
    assert (sim.failure[SIMULATED:] == NOT_SIMULATED).all()
    assert sim.outcome_counts() == run.summary["sim"]["outcomes"]
    assert (sim.score[~sim.held] == 0).all()
    assert len(run.baseline) == NUM_GRASPS and run.baseline.poses is None
    assert run.evaluation["after"]["successes"] == 21


def test_missing_optional_parts_are_listed_and_the_page_says_so(run_dir, tmp_path):
    root = tmp_path / "partial"
    root.mkdir()
    shutil.copyfile(run_dir / "unsimulated.h5", root / "box.h5")
    write_summary(root, "box", simulated=False, baseline=False, evaluated=False)
    run = load_run(root)
    assert run.dataset.sim is None and run.baseline is None and run.evaluation is None
    text = " ".join(run.missing)
    for part in ("No simulation", "No antipodal baseline", "No fine-tuning", "No evaluation"):
        assert part in text
    page = write_report(root).read_text()
    assert (root / "report.html").is_file()
    assert "No simulation results yet" in page and "No evaluation yet" in page
    assert "Not run yet: baseline, simulate, finetune, evaluate." in page
    data = embedded(page, "grasp-data")
    assert data["sim"] is None and set(data["stage"]) == {NOT_SIMULATED}
    assert len(data["index"]) == NUM_GRASPS


def test_run_with_only_a_summary_renders_without_a_3d_view(tmp_path):
    root = tmp_path / "early"
    root.mkdir()
    summary = {"summary_version": 1, "object": "drill", "gripper": "franka", "stages": {}}
    (root / "summary.json").write_text(json.dumps(summary))
    page = write_report(root).read_text()
    assert "No grasp dataset yet" in page and "No 3D view" in page
    assert 'id="grasp-data"' not in page and "plotly.js v" not in page


def test_odd_summary_fields_are_tolerated_and_files_report_is_the_default_out(tmp_path):
    root = tmp_path / "odd"
    root.mkdir()
    summary = {
        "summary_version": 1,
        "object": "drill",
        "files": {"dataset": "drill.h5", "baseline": None, "report": "out/custom.html"},
        "stages": {"finetune": "ran", "simulate": {"wall_s": "n/a", "status": "ran"}},
        "settings": {"num_grasps": 6500, "sim_limit": None},
        "evaluation": {"before": {"trials": 3}, "after": None},
    }
    (root / "summary.json").write_text(json.dumps(summary))
    out = write_report(root)
    assert out == root / "out" / "custom.html"
    page = out.read_text()
    assert "Run settings" in page and "6500" in page and "No evaluation yet" in page


def test_summary_naming_an_absent_sim_group_falls_back_to_the_newest(run_dir, tmp_path):
    root = tmp_path / "renamed"
    shutil.copytree(run_dir, root)
    summary = json.loads((root / "summary.json").read_text())
    summary["sim"]["group"] = "lift_only_99N"
    (root / "summary.json").write_text(json.dumps(summary))
    run = load_run(root)
    assert run.dataset.sim is not None and run.dataset.sim.name == "lift_turn_25N"
    assert any("lift_only_99N" in m for m in run.missing)


def _make(tmp_path: Path, case: str) -> Path:
    root = tmp_path / "run"
    if case == "no folder":
        return root
    if case == "a file":
        root.write_text("x")
        return root
    root.mkdir()
    text = {
        "no summary": None,
        "broken json": '{"summary_version": 1, "object": ',
        "not an object": "[1, 2]",
        "no version": '{"object": "x"}',
        "newer version": '{"summary_version": 99, "object": "x"}',
        "no object": '{"summary_version": 1}',
    }[case]
    if text is not None:
        (root / "summary.json").write_text(text)
    return root


@pytest.mark.parametrize(
    ("case", "message"),
    [
        ("no folder", "run folder not found"),
        ("a file", "is not a folder"),
        ("no summary", "no summary.json"),
        ("broken json", "not valid JSON (line 1"),
        ("not an object", "must hold a JSON object"),
        ("no version", "no summary_version"),
        ("newer version", "upgrade grasptune"),
        ("no object", "names no object"),
    ],
)
def test_bad_run_folder_is_a_one_line_error(tmp_path, case, message):
    with pytest.raises(GrasptuneError) as info:
        write_report(_make(tmp_path, case))
    assert message in str(info.value) and "\n" not in str(info.value)


def test_corrupt_dataset_and_bad_options_are_clear_errors(run_dir, tmp_path):
    root = tmp_path / "corrupt"
    root.mkdir()
    shutil.copyfile(run_dir / "summary.json", root / "summary.json")
    (root / "box.h5").write_text("not hdf5")
    with pytest.raises(GrasptuneError, match="not an HDF5 file"):
        write_report(root)
    with pytest.raises(GrasptuneError, match="--max-grasps"):
        write_report(run_dir, tmp_path / "r.html", max_grasps=0)
    with pytest.raises(GrasptuneError, match="is a folder"):
        write_report(run_dir, tmp_path)


# ---- the drawing ---------------------------------------------------------------------------------


def test_skeleton_is_the_gripper_at_first_contact_in_the_object_frame(rng):
    gripper = load_gripper("franka")
    half_w, t = gripper.max_opening / 2, gripper.finger_thickness
    travel = np.array([[0.01, 0.03]])
    local = gripper_skeletons(np.eye(4)[None], travel, gripper)[0]  # (7, 3), grasp frame
    tip, base = gripper.pad_length / 2, gripper.finger_base_x
    np.testing.assert_allclose(local[0], [tip, -half_w + 0.01 - t / 2, 0])
    np.testing.assert_allclose(local[1], [base, -half_w + 0.01 - t / 2, 0])
    np.testing.assert_allclose(local[3], [base - gripper.palm_depth, 0, 0])
    np.testing.assert_allclose(local[6], [tip, half_w - 0.03 + t / 2, 0])
    # Posed: each point is R p + o, checked one grasp at a time.
    from scipy.spatial.transform import Rotation

    poses = np.tile(np.eye(4), (5, 1, 1))
    poses[:, :3, :3] = Rotation.random(5, random_state=1).as_matrix()
    poses[:, :3, 3] = rng.normal(size=(5, 3))
    travels = rng.uniform(0, half_w, size=(5, 2))
    got = gripper_skeletons(poses, travels, gripper)
    for i in range(5):
        one = gripper_skeletons(np.eye(4)[None], travels[i : i + 1], gripper)[0]
        np.testing.assert_allclose(got[i], one @ poses[i, :3, :3].T + poses[i, :3, 3])


def _fake_dataset(n: int, rng, simulated: int) -> DatasetData:
    mu = rng.uniform(0, 2, n)
    failure = np.full(n, NOT_SIMULATED)
    failure[:simulated] = rng.integers(0, 3, simulated)
    held = failure == 0
    sim = SimData(
        "p", held, failure, np.where(held, rng.uniform(0, 1, n), 0.0), ("held", "a", "b"), {}
    )
    return DatasetData(Path("x.h5"), {}, mu, None, None, None, None, None, sim)


def test_drawn_grasps_are_spread_over_the_score_order(rng):
    ds = _fake_dataset(3000, rng, simulated=2000)
    idx = pick_grasps(ds, 300)
    assert len(idx) == 300 and (np.diff(idx) > 0).all()
    assert abs((idx < 2000).mean() - 2000 / 3000) < 0.01  # the simulated share is kept
    held = ds.sim.held[idx]
    assert abs(held.mean() - ds.sim.held.mean()) < 0.03
    all_scores, picked = ds.sim.score[ds.sim.held], ds.sim.score[idx][held]
    assert abs(np.median(picked) - np.median(all_scores)) < 0.05
    assert (pick_grasps(ds, 5000) == np.arange(3000)).all()


# ---- the page ------------------------------------------------------------------------------------


def _markup(page: str) -> str:
    """The page without the contents of its ``<script>`` elements (plotly.js cites URLs)."""
    return re.sub(r"(<script[^>]*>).*?(</script>)", r"\1\2", page, flags=re.S)


def test_page_is_self_contained_and_holds_every_section(report, run_dir):
    page = report.read_text()
    markup = _markup(page)
    assert not re.search(r"""(?:src|href|action)\s*=\s*["']?\s*(?:https?:)?//""", markup, re.I)
    assert "<link" not in markup and "@import" not in markup
    assert not re.search(r"""url\(\s*["']?(?!#)""", markup), "only local url(#id) references"
    assert re.search(r"<script>[^<]*plotly\.js v", page), "plotly.js must be inlined"
    for section in ("headline", "evaluation", "view", "scores", "funnel", "timings", "settings"):
        assert f'<section id="{section}">' in page
    assert page.count('<figure class="mpl"') == 4 and page.count("<svg") >= 4
    assert "40.0 % → 70.0 %" in page  # success before → after (fixture values)
    assert "[24.6, 57.7] %" in page and "dropped 4, no_candidate 3, blocked 2" in page
    assert "After: blocked 2: table at the pre-grasp 2." in page  # what the open hands hit
    assert "1.2 s" in page  # the paper's reference time
    assert "this invocation of run up to the report: 5 stage(s) ran" in page
    data = embedded(page, "grasp-data")
    assert len(data["index"]) == 150 and len(data["skeleton"][0]) == 3 * SKELETON_POINTS
    assert "150 of 200 grasps drawn" in page
    figure = embedded(page, "view3d-figure")
    assert [t["name"] for t in figure["data"]] == ["object", "grasps", "not simulated"]
    assert report.stat().st_size < 10e6
    assert not [p for p in report.parent.iterdir() if p.name != "report.html"], "temp file left"


def test_without_matplotlib_the_page_has_no_figures_and_says_why(run_dir, tmp_path, monkeypatch):
    import sys

    import grasptune.report

    monkeypatch.delitem(sys.modules, "grasptune.report.figures", raising=False)
    monkeypatch.delattr(grasptune.report, "figures", raising=False)
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib fails
    page = write_report(run_dir, tmp_path / "r.html", 20).read_text()
    assert "they need matplotlib" in page and '<figure class="mpl"' not in page
    assert len(embedded(page, "grasp-data")["index"]) == 20


def test_registering_the_verb_imports_no_visual_library():
    import subprocess
    import sys

    code = (
        "import sys, grasptune.report.commands; "
        "print(sorted(m for m in ('matplotlib', 'plotly', 'h5py') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_report_verb(run_dir, tmp_path):
    from grasptune.report.commands import register

    app = typer.Typer()

    @app.callback()
    def main() -> None:
        """grasptune (test app)."""

    register(app)
    out = tmp_path / "r.html"
    result = CliRunner().invoke(
        app, ["report", str(run_dir), "--out", str(out), "--max-grasps", "40"]
    )
    assert result.exit_code == 0, result.output
    assert len(embedded(out.read_text(), "grasp-data")["index"]) == 40
    result = CliRunner().invoke(app, ["report", str(tmp_path / "nope")])
    assert isinstance(result.exception, GrasptuneError)


# ---- in a real browser ---------------------------------------------------------------------------

CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    # WebGL without a GPU: ANGLE on SwiftShader, the software renderer Chromium ships.
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
]


def _browser_missing(reason: str):
    ci = os.environ.get("CI", "").strip().lower()
    if ci not in ("", "0", "false", "no"):
        pytest.fail(f"{reason}; CI={os.environ['CI']} requires the browser test to run")
    pytest.skip(reason)


def _chromium() -> str:
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        _browser_missing("playwright is not installed (pip install playwright)")
    exe = os.environ.get("GRASPTUNE_CHROMIUM") or shutil.which("chromium") or "/usr/bin/chromium"
    if not Path(exe).is_file():
        _browser_missing("Chromium is not installed (apt-get install chromium)")
    return exe


def _ink(png: bytes) -> tuple[float, np.ndarray]:
    """Fraction of pixels that are not near-white, and the RGB image."""
    import io

    from PIL import Image

    image = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=int)
    return float((image.min(axis=2) < 235).mean()), image


@pytest.mark.slow
def test_report_in_headless_chromium(report):
    exe = _chromium()
    from playwright.sync_api import sync_playwright

    data = embedded(report.read_text(), "grasp-data")
    stage, sim, fc = (np.asarray(data[k], dtype=float) for k in ("stage", "sim", "fc"))
    simulated = stage >= 0
    errors: list[str] = []
    requests: list[str] = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=exe, args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": 1280, "height": 900})
            page.on("pageerror", lambda e: errors.append(f"page error: {e}"))
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("request", lambda r: requests.append(r.url))
            page.goto(report.as_uri())
            page.wait_for_selector("#view3d[data-ready='1']", timeout=60_000)

            def drawn_counts() -> tuple[int, int]:
                lengths = page.evaluate(
                    "() => document.getElementById('view3d')._fullData"
                    ".filter(t => t.type === 'scatter3d').map(t => t.x.length)"
                )
                return tuple(n // (SKELETON_POINTS + 1) for n in lengths)

            names = page.evaluate(
                "() => document.getElementById('view3d')._fullData.map(t => t.name)"
            )
            assert names == ["object", "grasps", "not simulated"]
            assert page.locator("#view3d.js-plotly-plot").count() == 1
            assert page.locator("#view3d canvas").count() > 0  # the pixels are checked below
            figures = page.locator("figure.mpl svg")
            assert figures.count() == 4
            assert all(figures.nth(i).bounding_box()["width"] > 300 for i in range(4))

            def expect(coloured: int, grey: int) -> None:
                """Wait until the view shows these numbers of grasps, then check its traces."""
                page.wait_for_function(
                    "([c, n]) => { const d = document.getElementById('view3d').dataset;"
                    " return d.coloured === c && d.drawn === n; }",
                    arg=[str(coloured), str(coloured + grey)],
                    timeout=10_000,
                )
                assert drawn_counts() == (coloured, grey)

            held = stage == 0
            expect(int(held.sum()), 0)  # the view opens on the held grasps
            page.select_option("#f-stage", "all")
            expect(int(simulated.sum()), int((~simulated).sum()))  # the rest grey
            view = page.locator("#view3d")
            page.wait_for_timeout(300)
            ink_all, image_all = _ink(view.screenshot())

            page.fill("#f-min", "0.5")  # coloured by the rescored quality: simulated, >= 0.5
            expected = int((simulated & (sim >= 0.5)).sum())
            assert 0 < expected < simulated.sum()
            expect(expected, 0)
            assert page.input_value("#f-min-range") == "0.5"
            page.select_option("#f-colour", "fc")
            expect(int((fc >= 0.5).sum()), 0)
            page.select_option("#f-stage", "held")
            expect(int((held & (fc >= 0.5)).sum()), 0)
            page.fill("#f-min-range", "0.8")  # the slider sets the same threshold
            expect(int((held & (fc >= 0.8)).sum()), 0)
            assert page.input_value("#f-min") == "0.8"
            page.select_option("#f-stage", "all")
            page.select_option("#f-colour", "sim")
            page.fill("#f-min", "1.01")  # nothing scores above 1: the object alone
            expect(0, 0)
            page.wait_for_timeout(300)
            ink_none, image_none = _ink(view.screenshot())
            page.evaluate("() => Plotly.restyle('view3d', {visible: false}, [0])")
            page.wait_for_timeout(300)
            _, image_empty = _ink(view.screenshot())
        finally:
            browser.close()
    assert not errors, errors
    assert all(u.startswith(("file:", "data:", "blob:")) for u in requests), requests
    # The scene really draws (in software WebGL): hiding the object changes the plot, the grasps
    # cover much more of it, and their pixels carry the colour scale, not the object's grey. The
    # right-hand strip with the colour bar is left out of the comparison.
    scene = slice(None), slice(0, int(0.85 * image_all.shape[1]))
    mesh = np.abs(image_none - image_empty).sum(axis=2)[scene] > 60
    assert mesh.mean() > 0.005, "the object mesh did not draw"
    assert ink_all > ink_none + 0.02, (ink_all, ink_none)
    changed = np.abs(image_all - image_none).sum(axis=2)[scene] > 60
    colourful = np.ptp(image_all, axis=2)[scene] > 60  # far from grey: viridis, not the mesh
    assert (changed & colourful).mean() > 0.005
