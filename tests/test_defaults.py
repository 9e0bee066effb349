"""Every default ``grasptune VERB --help`` shows equals the Python API's (and grasptune.defaults).

The options are read from the click command the entry point runs (``typer.main.get_command``),
each option's ``.default`` converted from the CLI's unit (mm, degrees) to the API's (m, rad).
"""

import dataclasses
import inspect
import math
import re
import subprocess
import sys

import pytest
import typer

from grasptune import defaults
from grasptune.cli import app

MM = 1e-3


def field(cls, name):
    """The default of dataclass ``cls``'s field ``name`` (its factory's value for a factory)."""
    found = {f.name: f for f in dataclasses.fields(cls)}[name]
    if found.default_factory is not dataclasses.MISSING:
        return found.default_factory()
    return found.default


def param(function, name):
    """The default of ``function``'s argument ``name``."""
    return inspect.signature(function).parameters[name].default


def api_defaults() -> dict[str, dict[str, tuple[object, float | None]]]:
    """Per verb, per CLI option (Python name): the API's default and the factor from the CLI's
    unit to the API's (None: compared as is)."""
    from grasptune.batch.runner import BatchConfig
    from grasptune.evaluation.trials import EvaluateConfig, evaluate_objects
    from grasptune.export.exporter import export_dataset
    from grasptune.learn.model import ModelConfig
    from grasptune.learn.stages import DataOptions, finetune_model
    from grasptune.learn.train import FINETUNE_DEFAULTS, TrainConfig
    from grasptune.pipeline import GenerateConfig
    from grasptune.plan.planner import GraspPlanner
    from grasptune.reconstruct.fusion import FusionConfig
    from grasptune.reconstruct.plan import plan_views
    from grasptune.reconstruct.synthetic import render_capture_file
    from grasptune.report import write_report
    from grasptune.sensing.camera import D435_COLOUR_640
    from grasptune.sensing.sensor import get_sensor
    from grasptune.sim.protocol import SimProtocol
    from grasptune.sim.runner import SimulateConfig
    from grasptune.workflow.stages import RunConfig

    deg = math.pi / 180
    elevation = param(plan_views, "elevation_deg")
    train = TrainConfig()
    return {
        "generate": {
            "gripper": (field(GenerateConfig, "gripper"), None),
            "method": (field(GenerateConfig, "method"), None),
            "num_grasps": (field(GenerateConfig, "num_grasps"), None),
            "seed": (field(GenerateConfig, "seed"), None),
            "spacing": (field(GenerateConfig, "spacing"), MM),
            "region_points": (field(GenerateConfig, "region_points"), None),
            "units": (field(GenerateConfig, "units"), None),
            "directions": (field(GenerateConfig, "num_directions"), None),
            "rolls": (field(GenerateConfig, "num_rolls"), None),
            "dedup_distance": (field(GenerateConfig, "dedup_distance"), MM),
            "dedup_angle": (field(GenerateConfig, "dedup_angle_deg"), None),
            "contacts": (field(GenerateConfig, "contact_model"), None),
            "normal_radius": (field(GenerateConfig, "normal_radius"), MM),
            "observed_only": (field(GenerateConfig, "observed_only"), None),
        },
        "info": {},
        "warmup": {},
        "simulate": {
            "workers": (field(SimulateConfig, "workers"), None),
            "friction": (field(SimProtocol, "friction"), None),
            "max_close_shift": (field(SimProtocol, "max_close_shift"), MM),
            "max_close_rotation": (field(SimProtocol, "max_close_rotation"), deg),
            "max_slip": (field(SimProtocol, "max_slip"), MM),
            "max_slip_rotation": (field(SimProtocol, "max_slip_rotation"), deg),
        },
        "train": {
            "labels": (defaults.TRAIN_LABELS, None),
            "epochs": (train.epochs, None),
            "learning_rate": (train.learning_rate, None),
            "batch_size": (train.batch_size, None),
            "scene_views": (field(DataOptions, "scene_views"), None),
            "scene_labels": (defaults.TRAIN_SCENE_LABELS, None),
            "scene_physics": (field(DataOptions, "scene_physics"), None),
            "centroid": (field(ModelConfig, "centroid_input"), None),
            "seed": (train.seed, None),
        },
        "finetune": {
            "labels": (field(DataOptions, "labels"), None),
            "epochs": (FINETUNE_DEFAULTS.epochs, None),
            "learning_rate": (FINETUNE_DEFAULTS.learning_rate, None),
            "scene_views": (field(DataOptions, "scene_views"), None),
            "scene_labels": (field(DataOptions, "scene_labels"), None),
            "scene_physics": (field(DataOptions, "scene_physics"), None),
            "rounds": (param(finetune_model, "rounds"), None),
            "seed": (field(DataOptions, "seed"), None),
        },
        "evaluate": {
            "trials": (field(EvaluateConfig, "trials"), None),
            "seed": (field(EvaluateConfig, "seed"), None),
            "scorer": (defaults.SCORER, None),
            "ceiling": (field(EvaluateConfig, "ceiling"), None),
            "ceiling_draws": (field(EvaluateConfig, "ceiling_draws"), None),
            "physics": (field(EvaluateConfig, "physics"), None),
            "units": (param(evaluate_objects, "units"), None),
        },
        "plan": {
            "gripper": (param(GraspPlanner, "gripper"), None),
            "top": (param(GraspPlanner.plan, "top"), None),
            "frame": (0, None),
            "num_samples": (param(GraspPlanner, "num_samples"), None),
            "sensor": (param(GraspPlanner, "sensor"), None),
            "seed": (param(GraspPlanner.plan, "seed"), None),
        },
        "batch": {
            "workers": (field(BatchConfig, "workers"), None),
            "gripper": (field(GenerateConfig, "gripper"), None),
            "method": (field(GenerateConfig, "method"), None),
            "num_grasps": (field(GenerateConfig, "num_grasps"), None),
            "seed": (field(GenerateConfig, "seed"), None),
            "spacing": (field(GenerateConfig, "spacing"), MM),
            "units": (field(GenerateConfig, "units"), None),
            "simulate": (True, None),
        },
        "run": {
            name: (field(RunConfig, name), None)
            for name in (
                "gripper",
                "num_grasps",
                "seed",
                "baseline",
                "workers",
                "units",
                "scene_views",
                "rounds",
                "trials",
                "ceiling",
                "physics",
                "report_max_grasps",
            )
        }
        | {"spacing": (field(RunConfig, "spacing"), MM)},
        "report": {"max_grasps": (param(write_report, "max_grasps"), None)},
        "export": {
            "scores": (param(export_dataset, "scores"), None),
        },
        "capture-plan": {
            "views": (param(plan_views, "num_views"), None),
            "fill": (param(plan_views, "fill"), None),
            "target": (tuple(param(plan_views, "target")), None),
            "min_elevation": (elevation[0], None),
            "max_elevation": (elevation[1], None),
            "width": (D435_COLOUR_640.width, None),
            "height": (D435_COLOUR_640.height, None),
        },
        "render-capture": {
            "sensor": (defaults.SENSOR, None),
            "noise_scale": (param(get_sensor, "noise_scale"), None),
            "seed": (param(render_capture_file, "seed"), None),
            "units": (param(render_capture_file, "units"), None),
        },
        "reconstruct": {
            "voxel_size": (field(FusionConfig, "voxel_size"), MM),
            "trunc_voxels": (field(FusionConfig, "trunc_voxels"), None),
            "max_edge": (field(FusionConfig, "max_edge"), MM),
            "smoothing": (field(FusionConfig, "smoothing_iterations"), None),
            "smoothing_filter": (field(FusionConfig, "smoothing_filter"), None),
            "seed": (field(FusionConfig, "seed"), None),
        },
    }


def cli_options(verb: str) -> dict:
    """The click options of ``grasptune VERB`` by Python name (``--help`` left out)."""
    command = typer.main.get_command(app).commands[verb]
    return {p.name: p for p in command.params if p.name != "help" and p.param_type_name == "option"}


def test_every_verb_is_checked():
    assert set(typer.main.get_command(app).commands) == set(api_defaults())


@pytest.mark.parametrize("verb", sorted(api_defaults()))
def test_cli_defaults_equal_the_api(verb):
    expected = api_defaults()[verb]
    options = cli_options(verb)
    # Every option with a default of its own is checked; None ("not set") and off flags are not.
    has_default = {
        n for n, o in options.items() if o.default is not None and o.default is not False
    }
    assert has_default == set(expected), f"{verb}: options without a check, or checks of none"
    for name, (api, factor) in expected.items():
        value = options[name].default
        if name == "target":
            value = tuple(float(x) for x in value.split(","))
        elif factor is not None:
            value = value * factor
        if isinstance(api, float):
            assert value == pytest.approx(api, rel=1e-12), f"{verb} --{name}"
        else:
            assert value == api, f"{verb} --{name}"


def test_defaults_stated_in_help_texts():
    """Defaults written into a help text (options whose own default is "not set")."""
    from grasptune.constants import MAX_LABELLED_FRICTION
    from grasptune.learn.scenes import SCENE_CANDIDATES
    from grasptune.sim.protocol import DEFAULT_DENSITY

    stated = {
        ("generate", "max_friction"): MAX_LABELLED_FRICTION,
        ("simulate", "density"): DEFAULT_DENSITY,
        ("evaluate", "density"): DEFAULT_DENSITY,
        ("train", "scene_candidates"): SCENE_CANDIDATES,
        ("finetune", "scene_candidates"): SCENE_CANDIDATES,
        ("export", "object_id"): defaults.GRASPNET_OBJECT_ID,
    }
    for (verb, name), api in stated.items():
        text = cli_options(verb)[name].help
        match = re.search(r"\(default ([0-9.]+)", text)
        assert match and float(match.group(1)) == api, f"{verb} --{name}: {text}"


def test_run_uses_each_stage_verbs_defaults():
    run = cli_options("run")
    pairs = {
        "gripper": ("generate", "gripper"),
        "num_grasps": ("generate", "num_grasps"),
        "workers": ("simulate", "workers"),
        "scene_views": ("finetune", "scene_views"),
        "trials": ("evaluate", "trials"),
        "physics": ("evaluate", "physics"),
        "report_max_grasps": ("report", "max_grasps"),
    }
    for name, (verb, option) in pairs.items():
        assert run[name].default == cli_options(verb)[option].default, f"run --{name}"


def test_headline_defaults():
    """The figures the README quotes: 6,500 grasps, 4096 x 64 orientations, 750 region points,
    3 mm spacing, 25 N (the built-in grippers' force cap), 30 trials."""
    from grasptune.gripper import load_gripper

    assert defaults.NUM_GRASPS == 6500
    assert (defaults.NUM_DIRECTIONS, defaults.NUM_ROLLS) == (4096, 64)
    assert defaults.REGION_POINTS == 750
    assert defaults.SPACING == pytest.approx(0.003)
    assert defaults.TRIALS == 30
    for name in ("franka", "robotiq_2f85"):
        assert load_gripper(name).force_limit == 25.0


def test_import_is_light():
    code = (
        "import sys, grasptune.defaults; "
        "print(' '.join(sorted({m.split('.')[0] for m in sys.modules})))"
    )
    loaded = set(
        subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, check=True
        ).stdout.split()
    )
    heavy = {"torch", "mujoco", "trimesh", "open3d", "scipy", "numba", "h5py", "typer", "ray"}
    assert "grasptune" in loaded
    assert not loaded & heavy, loaded & heavy
