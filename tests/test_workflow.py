"""``grasptune run``: every stage in one folder, skipped when up to date, resumable."""

from __future__ import annotations

import json
import shutil
from dataclasses import replace
from pathlib import Path

import pytest
import trimesh

from grasptune.cli import main
from grasptune.errors import GrasptuneError
from grasptune.io.hashing import file_sha256
from grasptune.workflow.layout import RunLayout
from grasptune.workflow.runner import run_object
from grasptune.workflow.stages import RunConfig, SilentHooks
from grasptune.workflow.state import RunState

# Small but real: every stage runs its real code (MuJoCo trials, fine-tuning, evaluation).
SMALL = RunConfig(num_grasps=150, epochs=1, scene_views=0, trials=2, report_max_grasps=50)


class Recorder(SilentHooks):
    """Hooks that remember what the run said."""

    def __init__(self) -> None:
        self.planned: list[str] = []
        self.finished: list[tuple[str, str]] = []
        self.notes: list[str] = []

    def plan(self, stages: list[str]) -> None:
        self.planned = list(stages)

    def finish(self, stage: str, status: str, wall_s: float) -> None:
        self.finished.append((stage, status))

    def note(self, text: str) -> None:
        self.notes.append(text)


@pytest.fixture(scope="module")
def box_mesh(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("objects") / "box.obj"
    trimesh.creation.box((0.04, 0.05, 0.1)).export(path)
    return path


@pytest.fixture(scope="module")
def finished_run(box_mesh, tmp_path_factory) -> tuple[Path, dict, Recorder]:
    run_dir = tmp_path_factory.mktemp("runs") / "box"
    hooks = Recorder()
    summary = run_object(box_mesh, run_dir, SMALL, hooks)
    return run_dir, summary, hooks


def test_a_run_makes_every_output_and_a_complete_summary(finished_run):
    run_dir, summary, hooks = finished_run
    names = ["generate", "baseline", "simulate", "finetune", "evaluate", "report"]
    assert hooks.planned == names
    assert hooks.finished == [(n, "ran") for n in names]
    assert list(summary["stages"]) == names
    assert all(s["wall_s"] > 0 for s in summary["stages"].values())
    for name in ("box.h5", "box_antipodal.h5", "box.pt", "evaluation.json", "report.html"):
        assert (run_dir / name).is_file(), name
    assert summary == json.loads((run_dir / "summary.json").read_text())
    assert summary["num_grasps"] == 150
    assert summary["funnel"]["kept"] == 150
    assert summary["baseline"]["num_grasps"] == 150
    sim = summary["sim"]
    assert sim["trials"] == 150 and sum(sim["outcomes"].values()) == 150
    assert summary["held_rate"] == pytest.approx(sim["held"] / 150)
    for key in ("success_before", "success_after"):
        assert 0.0 <= summary[key] <= 1.0
    before = summary["evaluation"]["before"]
    assert before["trials"] == 2 and summary["success_before"] == before["successes"] / 2
    evaluation = json.loads((run_dir / "evaluation.json").read_text())
    assert len(evaluation["results"]["after"]["records"]) == 2
    assert not (run_dir / ".evaluation.partial.jsonl").exists()


def test_a_second_run_skips_every_stage_and_changes_nothing(finished_run, box_mesh):
    run_dir, _, _ = finished_run
    hashes = {p.name: file_sha256(p) for p in run_dir.iterdir() if p.suffix in (".h5", ".pt")}
    hooks = Recorder()
    summary = run_object(box_mesh, run_dir, SMALL, hooks)
    assert {status for _, status in hooks.finished} == {"skipped"}
    assert {s["status"] for s in summary["stages"].values()} == {"skipped"}
    assert hashes == {name: file_sha256(run_dir / name) for name in hashes}


def test_the_cli_resumes_a_finished_run_and_prints_the_summary(finished_run, box_mesh, capsys):
    run_dir, _, _ = finished_run
    args = ["run", str(box_mesh), "--out", str(run_dir), "--num-grasps", "150", "--epochs", "1"]
    args += ["--scene-views", "0", "--trials", "2", "--report-max-grasps", "50"]
    assert main(args) == 0
    err = capsys.readouterr().err
    assert "generate: up to date" in err and "grasp success in simulation" in err
    assert "held in simulation" in err


@pytest.mark.slow
def test_a_changed_setting_reruns_only_the_stages_that_depend_on_it(finished_run, box_mesh):
    run_dir, _, _ = finished_run
    copy = run_dir.parent / "box_more_trials"
    shutil.copytree(run_dir, copy)
    hooks = Recorder()
    summary = run_object(box_mesh, copy, replace(SMALL, trials=3), hooks)
    assert dict(hooks.finished) == {
        "generate": "skipped",
        "baseline": "skipped",
        "simulate": "skipped",
        "finetune": "skipped",
        "evaluate": "ran",
        "report": "ran",
    }
    assert summary["evaluation"]["before"]["trials"] == 3
    assert "evaluate: redone: its settings or inputs changed" in hooks.notes
    # only the third trial ran: the first two are the finished evaluation's (trial t is seeded
    # by (seed, t) alone)
    assert "evaluate: 2 trial(s) read from the last evaluation" in hooks.notes
    first = json.loads((run_dir / "evaluation.json").read_text())["results"]
    more = json.loads((copy / "evaluation.json").read_text())["results"]
    for model in ("before", "after"):
        assert more[model]["records"][:2] == first[model]["records"]
    # fewer trials: the first of them, none run again
    hooks = Recorder()
    fewer = run_object(box_mesh, copy, replace(SMALL, trials=1), hooks)
    assert "evaluate: 1 trial(s) read from the last evaluation" in hooks.notes
    assert fewer["evaluation"]["before"]["trials"] == 1
    # records edited by hand are not trusted: every trial runs again
    edited = json.loads((copy / "evaluation.json").read_text())
    edited["results"]["before"]["records"][0]["success"] ^= True
    (copy / "evaluation.json").write_text(json.dumps(edited))
    hooks = Recorder()
    run_object(box_mesh, copy, replace(SMALL, trials=2), hooks)
    assert not any("read from" in note for note in hooks.notes)


@pytest.mark.slow
def test_force_reuses_no_finished_trial(finished_run, box_mesh, monkeypatch):
    """``run --force`` runs every trial again, even where the trials' settings are those of
    the finished evaluation (here held fixed: a forced run's new model would change them)."""
    from grasptune.workflow import stages

    run_dir, _, _ = finished_run
    copy = run_dir.parent / "box_forced"
    shutil.copytree(run_dir, copy)
    monkeypatch.setattr(stages, "_trial_settings", lambda ctx: {"stage": "evaluate", "fixed": 1})
    run_object(box_mesh, copy, replace(SMALL, trials=1), Recorder())
    hooks = Recorder()
    run_object(box_mesh, copy, SMALL, hooks)
    assert "evaluate: 1 trial(s) read from the last evaluation" in hooks.notes
    hooks = Recorder()
    forced = run_object(box_mesh, copy, SMALL, hooks, force=True)
    assert set(dict(hooks.finished).values()) == {"ran"}
    assert not any("read from" in note for note in hooks.notes)
    assert forced["evaluation"]["before"]["trials"] == 2


def test_an_interrupted_evaluation_continues_from_its_checkpoint(
    finished_run, box_mesh, monkeypatch
):
    run_dir, summary, _ = finished_run
    copy = run_dir.parent / "box_interrupted"
    shutil.copytree(run_dir, copy)
    (copy / "evaluation.json").unlink()
    state = RunState.load(copy / "run.json")
    state.forget("evaluate")

    class StopAfterFirstTrial(Recorder):
        def advance(self, done, total=None):
            if done == 1 and self.finished[-1][0] == "finetune":
                raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_object(box_mesh, copy, SMALL, StopAfterFirstTrial())
    partial = (copy / ".evaluation.partial.jsonl").read_text().splitlines()
    assert len(partial) == 2  # the header and trial 0

    # interrupted again while the checkpoint is rewritten at the start: the trial is kept
    write_text = Path.write_text
    torn = []

    def torn_write(path, text, *args, **kwargs):
        if ".evaluation.partial" not in path.name:
            return write_text(path, text, *args, **kwargs)
        torn.append(path)
        with open(path, "w") as handle:
            handle.write(text[: len(text) // 2])
        raise KeyboardInterrupt

    with monkeypatch.context() as patch:
        patch.setattr(Path, "write_text", torn_write)
        with pytest.raises(KeyboardInterrupt):
            run_object(box_mesh, copy, SMALL, Recorder())
    assert torn and (copy / ".evaluation.partial.jsonl").read_text().splitlines() == partial
    hooks = Recorder()
    resumed = run_object(box_mesh, copy, SMALL, hooks)
    assert "evaluate: 1 trial(s) read from the checkpoint" in hooks.notes
    assert dict(hooks.finished)["evaluate"] == "ran"
    for model in ("before", "after"):
        drop = {"seconds", "ci95"}
        got = {k: v for k, v in resumed["evaluation"][model].items() if k not in drop}
        want = {k: v for k, v in summary["evaluation"][model].items() if k not in drop}
        assert got == want


def test_a_modified_output_is_redone(finished_run, box_mesh):
    run_dir, _, _ = finished_run
    copy = run_dir.parent / "box_touched"
    shutil.copytree(run_dir, copy)
    with open(copy / "evaluation.json", "a") as handle:
        handle.write(" ")
    hooks = Recorder()
    run_object(box_mesh, copy, SMALL, hooks)
    assert dict(hooks.finished)["evaluate"] == "ran"
    assert dict(hooks.finished)["finetune"] == "skipped"
    assert "evaluate: redone: a file it wrote was changed or removed" in hooks.notes


@pytest.mark.slow
def test_an_edited_mesh_reruns_every_stage(finished_run, tmp_path):
    run_dir, _, _ = finished_run
    copy = tmp_path / "box_edited"
    shutil.copytree(run_dir, copy)
    edited = tmp_path / "box.obj"  # same name, another shape
    trimesh.creation.box((0.04, 0.05, 0.09)).export(edited)
    hooks = Recorder()
    summary = run_object(edited, copy, SMALL, hooks)
    assert {status for _, status in hooks.finished} == {"ran"}
    assert summary["input"]["sha256"] == file_sha256(edited)


def test_run_state_says_why_a_stage_is_redone(tmp_path, monkeypatch):
    import grasptune.workflow.state as state_module

    state = RunState.load(tmp_path / "run.json")
    (tmp_path / "a.txt").write_text("a")
    state.finish("one", "k1", ["a.txt"], 1.5, {})
    assert state.redo_reason("one", "k1") is None  # up to date
    assert state.redo_reason("two", "k1") is None  # never ran
    assert state.redo_reason("one", "k2") == "its settings or inputs changed"
    monkeypatch.setattr(state_module, "code_version", lambda: "0.1.0+000000000000")
    assert "grasptune's code changed since it ran" in RunState.load(state.path).redo_reason(
        "one", "k2"
    )
    (tmp_path / "a.txt").write_text("b")
    assert state.redo_reason("one", "k1") == "a file it wrote was changed or removed"
    # a state written before code versions were recorded, and one with a field of a later one
    data = json.loads(state.path.read_text())
    del data["stages"]["one"]["code_version"]
    data["stages"]["one"]["from_a_later_version"] = 1
    state.path.write_text(json.dumps(data))
    older = RunState.load(state.path)
    assert "ran before grasptune recorded its code version" in older.redo_reason("one", "k2")


def test_run_state_records_keys_and_hashes(tmp_path):
    state = RunState.load(tmp_path / "run.json")
    (tmp_path / "a.txt").write_text("a")
    state.finish("one", "k1", ["a.txt"], 1.5, {"x": 1})
    again = RunState.load(tmp_path / "run.json")
    assert again.up_to_date("one", "k1")
    assert not again.up_to_date("one", "k2")
    assert not again.up_to_date("two", "k1")
    assert again.output_sha("one", "a.txt") == file_sha256(tmp_path / "a.txt")
    (tmp_path / "a.txt").write_text("b")
    assert not again.up_to_date("one", "k1")
    (tmp_path / "run.json").write_text("{not json")
    with pytest.raises(GrasptuneError, match="not a grasptune run state"):
        RunState.load(tmp_path / "run.json")


def test_bad_inputs_are_clear_errors(finished_run, box_mesh, tmp_path, capsys):
    run_dir, _, _ = finished_run
    with pytest.raises(GrasptuneError, match="input not found"):
        run_object(tmp_path / "missing.obj", tmp_path / "r", SMALL)
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(GrasptuneError, match="neither a mesh"):
        run_object(tmp_path / "notes.txt", tmp_path / "r", SMALL)
    other = tmp_path / "other.obj"
    shutil.copy(box_mesh, other)
    with pytest.raises(GrasptuneError, match="run folder of 'box'"):
        run_object(other, run_dir, SMALL)
    (tmp_path / "afile").write_text("x")
    with pytest.raises(GrasptuneError, match="is a file"):
        run_object(box_mesh, tmp_path / "afile", SMALL)
    with pytest.raises(GrasptuneError, match="trials"):
        RunConfig(trials=0)
    assert main(["run", str(tmp_path / "missing.obj"), "--out", str(tmp_path / "r")]) == 2
    assert "input not found" in capsys.readouterr().err
    assert main(["run", str(box_mesh), "--out", str(tmp_path / "r"), "--spacing", "0.1"]) == 2
    assert "--spacing" in capsys.readouterr().err
    assert main(["run", str(box_mesh), "--out", str(tmp_path / "r"), "--units", "in"]) == 2
    assert "--units" in capsys.readouterr().err
    assert not (tmp_path / "r" / "summary.json").exists()


def test_layout_names_every_file_after_the_object(tmp_path):
    layout = RunLayout(tmp_path, "drill")
    assert layout.dataset.name == "drill.h5" and layout.baseline.name == "drill_antipodal.h5"
    assert layout.relative(layout.model) == "drill.pt"


@pytest.mark.slow
def test_a_capture_folder_is_reconstructed_then_run_and_evaluated_on_the_true_mesh(tmp_path):
    box = tmp_path / "box_true.obj"
    trimesh.creation.box((0.05, 0.04, 0.07)).export(box)
    plan, captures = tmp_path / "plan.json", tmp_path / "crate"
    size = ["--width", "200", "--height", "150"]
    assert main(["capture-plan", "--views", "12", "--object-distance", "0.3", *size,
                 "--out", str(plan)]) == 0  # fmt: skip
    assert main(["render-capture", str(box), "--plan", str(plan), "--out", str(captures)]) == 0
    hooks = Recorder()
    summary = run_object(captures, tmp_path / "run", replace(SMALL, baseline=False), hooks)
    assert [name for name, _ in hooks.finished][:2] == ["reconstruct", "generate"]
    assert "baseline" not in summary["stages"] and summary["baseline"] is None
    assert summary["object"] == "crate" and summary["input"]["kind"] == "captures"
    mesh = trimesh.load(tmp_path / "run" / summary["files"]["mesh"])
    assert mesh.is_watertight
    assert summary["reconstruction"]["frames"] == 12
    assert (tmp_path / "run" / "crate.reconstruction.json").is_file()
    record = RunState.load(tmp_path / "run" / "run.json").stages["reconstruct"]
    assert set(record.outputs) == {"crate.obj", "crate.reconstruction.json", "crate.observed.npz"}
    assert Path(summary["evaluation"]["object"]) == box.resolve()
    assert "true mesh" in summary["evaluation"]["object_why"]
    assert summary["num_grasps"] == 150


def test_an_interrupted_run_command_exits_130_and_says_a_rerun_continues(
    box_mesh, tmp_path, capsys, monkeypatch
):
    import grasptune.workflow.runner as runner

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(runner, "run_object", interrupted)
    assert main(["run", str(box_mesh), "--out", str(tmp_path / "r")]) == 130
    assert "finished stages are kept and a re-run continues" in capsys.readouterr().err


def test_run_refuses_rounds_its_table_views_cannot_give_a_view_each():
    with pytest.raises(GrasptuneError, match="--rounds 3 needs at least 3 table views"):
        RunConfig(scene_views=2, rounds=3)
    with pytest.raises(GrasptuneError, match="--rounds must be at least 1"):
        RunConfig(rounds=0)
    assert RunConfig(scene_views=0, rounds=1).rounds == 1


def test_spacing_and_units_reach_generate_and_the_evaluation(tmp_path, box_mesh):
    from types import SimpleNamespace

    from grasptune.workflow import stages

    config = RunConfig(spacing=0.002, units="mm")
    ctx = SimpleNamespace(config=config, mesh=box_mesh, captures=False)
    generate = stages._generate_config(ctx, "orientation")
    assert (generate.spacing, generate.units) == (0.002, "mm")
    assert stages._evaluation_units(ctx) == "mm"
    # a capture's true mesh (or its reconstruction) is read as generate reads it by default
    assert stages._evaluation_units(SimpleNamespace(config=config, captures=True)) == "auto"
