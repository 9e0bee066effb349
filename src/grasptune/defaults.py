"""Every default a user can set, defined once: the CLI, the Python configs and ``run`` read these.

Values are SI (metres, radians, kilograms, newtons) unless the name ends in ``_DEG``; where the
command line shows another unit (millimetres, degrees) the docstring says so and the CLI converts
(``tests/test_defaults.py`` checks every ``--help`` default against these and the configs).
Not listed: flags that are off unless given (``--overwrite``, ``--force``, ``--json``) and
options whose default is "not set", resolved from elsewhere: the force cap from the gripper spec
(25 N for the built-in grippers), a mass from the dataset, ``--base-offset`` from the gripper.

Importing this module imports numpy at most (through :mod:`grasptune.learn.scenes`, which holds
the table-view defaults).
"""

from __future__ import annotations

import math

from grasptune import constants as _constants

SEED = 0
"""Random seed of every verb (``--seed``); the same seed gives the same result."""

# generate

GRIPPER = "franka"
"""Built-in gripper of ``generate``, ``run`` and ``evaluate`` (``--gripper``)."""
METHOD = "orientation"
"""Grasp sampler of ``generate`` (``--method``): the orientation method, or ``antipodal``."""
NUM_GRASPS = 6500
"""Distinct grasps ``generate`` and ``run`` keep (``--num-grasps``)."""
SPACING = 0.003
"""Surface sample spacing, m (CLI: mm): every finger box (>= 10 mm thick) holds several samples
of any surface passing through it."""
REGION_POINTS = 750
"""Points per closing region in the dataset (PointNetGPD's main model uses 750)."""
MESH_UNITS = "auto"
"""Units of an input mesh for ``generate`` and ``render-capture`` (``--units``): auto, m, cm or
mm."""
NUM_DIRECTIONS = 4096
"""Approach directions of the orientation method (``--directions``)."""
NUM_ROLLS = 64
"""Rolls about each approach direction (``--rolls``, even)."""
DEDUP_DISTANCE = 0.005
"""Duplicate tolerance of grasp centres, m (CLI: mm)."""
DEDUP_ANGLE_DEG = 10.0
"""Duplicate tolerance of grasp orientations, degrees (as ``GenerateConfig`` stores it)."""
MAX_FRICTION = _constants.MAX_LABELLED_FRICTION
"""Largest force-closure μ a kept grasp may need (2.0, the top of PointNetGPD's sweep); a
reconstruction's sidecar may advise less."""
NORMAL_RADIUS = _constants.CONTACT_NORMAL_RADIUS
"""Contact normals are the mean surface normal within this radius, m (CLI: mm; 0: each
contact triangle's own normal)."""
CONTACT_MODEL = "pads"
"""Where ``generate`` puts a grasp's contacts (``--contacts``): where the pads first touch over
their whole face (``pads``), or where the closing axis through the grasp point meets the surface
(``centre-line``, Dex-Net's and PointNetGPD's contacts)."""
OBSERVED_ONLY = True
"""On a reconstruction, keep only grasps whose contacts rest on surface a camera saw."""

# simulate

SIM_WORKERS = 2
"""Simulation threads of ``simulate`` and ``run`` (``--workers``)."""
FRICTION = 1.0
"""Pad-object Coulomb friction (``--friction``; derivation: :mod:`grasptune.sim.protocol`)."""
DENSITY = 500.0
"""Object density, kg/m^3, when neither a mass nor a density is given (see
:mod:`grasptune.sim.protocol`)."""
MAX_CLOSE_SHIFT = 0.02
"""A grasp fails when closing moves the object further, m (CLI: mm)."""
MAX_CLOSE_ROTATION = math.radians(20.0)
"""A grasp fails when closing turns the object further, rad (CLI: degrees)."""
MAX_SLIP = 0.02
"""Past this displacement relative to the hand the object is dropped, m (CLI: mm)."""
MAX_SLIP_ROTATION = math.radians(25.0)
"""Past this rotation relative to the hand the object is dropped, rad (CLI: degrees)."""

# train, finetune

TRAIN_LABELS = "friction"
"""Labels of ``train`` (``--labels``): force-closure friction classes."""
FINETUNE_LABELS = "auto"
"""Labels of ``finetune`` (``--labels``): the simulation's where the dataset has one."""
TRAIN_EPOCHS = 5
"""Passes over the data of ``train`` (``--epochs``)."""
FINETUNE_EPOCHS = 3
"""Passes over the data of ``finetune`` and ``run`` (``--epochs``)."""
TRAIN_LEARNING_RATE = 1e-3
"""Adam's initial step size of ``train`` (``--learning-rate``)."""
FINETUNE_LEARNING_RATE = 5e-4
"""Adam's initial step size of ``finetune`` (``--learning-rate``): half of training's."""
BATCH_SIZE = 64
"""Examples per optimiser step (``train --batch-size``; ``finetune`` uses it too)."""
SCENE_VIEWS = 96
"""Simulated table views per object added to the training data (``--scene-views``;
:mod:`grasptune.learn.scenes`): :data:`SCENE_CANDIDATES` labelled in each, about 5,400 per
object. 96 rather than 48: as good or better on every novel object, with fewer paired losses
(``benchmarks/RESULTS.md``, "48 against 96 table views")."""
FINETUNE_ROUNDS = 1
"""Chained fine-tunes that share the table views (``finetune --rounds``;
:func:`grasptune.learn.stages.finetune_model`): each next round's views label the picks of the
previous round's model."""
SCENE_CANDIDATES = 56
"""Candidates labelled per table view (``--scene-candidates``): the model's top 16 and a uniform
random draw of the others (a view holds ~500)."""
TRAIN_SCENE_LABELS = "force-closure"
"""How ``train`` labels table-view candidates (``--scene-labels``): on the true mesh."""
FINETUNE_SCENE_LABELS = "executed"
"""How ``finetune`` labels table-view candidates (``--scene-labels``): executed in MuJoCo."""
SCENE_PHYSICS_SETTING = "training"
"""Physics of executed table views (``--scene-physics``): drawn per view, or ``nominal``."""
CENTROID_INPUT = True
"""The network also takes the object's visible centroid in the grasp frame (``--centroid``)."""

# evaluate, run

TRIALS = 30
"""Evaluation trials per object and model (``--trials``)."""
SCORER = "model"
"""What ranks ``evaluate``'s candidates (``--scorer``): the network, or a reference."""
EVALUATE_CEILING = 0
"""Further candidates ``evaluate`` executes per trial after the pick (``--ceiling``)."""
RUN_CEILING = 4
"""Further candidates ``run`` executes per evaluation trial after each model's pick (its
ceiling and ranking gap)."""
PHYSICS = "perturbed"
"""Evaluation physics (``--physics``): drawn per trial around the nominal values, or nominal."""
BASELINE = True
"""``run`` also times the antipodal baseline (``--baseline``)."""

# report

REPORT_MAX_GRASPS = 600
"""Grasps drawn in the report's 3D view (``--max-grasps``): keeps the page near 5 MB."""

# export

EXPORT_SCORES = "auto"
"""Scores ``export`` writes (``--scores``): the simulation's where the dataset has one."""
GRASPNET_OBJECT_ID = 0
"""GraspNet object id column of ``export`` (``--object-id``)."""

# capture-plan, render-capture, reconstruct

CAPTURE_VIEWS = 32
"""Views of a capture plan (``--views``)."""
CAPTURE_FILL = 0.7
"""Share of the narrower field of view that the object's bounding sphere fills (``--fill``)."""
CAPTURE_TARGET = (0.0, 0.0, 0.0)
"""Object centre of a capture plan, m, world frame, z up (``--target``)."""
CAPTURE_ELEVATION_DEG = (15.0, 80.0)
"""Elevation band of the views, degrees above the table (as the plan stores it): lower views
see the object edge-on, above 80° the look-at frame's "up" degenerates."""
IMAGE_WIDTH = 640
"""Capture image width, px: the D435's colour stream (``--width``)."""
IMAGE_HEIGHT = 480
"""Capture image height, px (``--height``)."""
SENSOR = "d435"
"""Depth noise model of ``render-capture`` (``--sensor``)."""
NOISE_SCALE = 1.0
"""Factor on the sensor's depth noise σ (``--noise-scale``)."""
VOXEL_SIZE = 0.0015
"""TSDF voxel edge of ``reconstruct``, m (CLI: mm)."""
TRUNC_VOXELS = 4.0
"""TSDF truncation distance, voxels (``--trunc-voxels``)."""
MAX_EDGE = 0.002
"""No edge of the reconstructed mesh is longer, m (CLI: mm)."""
SMOOTHING_ITERATIONS = 10
"""Mesh smoothing passes of ``reconstruct`` (``--smoothing``)."""
SMOOTHING_FILTER = "laplacian"
"""Smoothing filter of ``reconstruct`` (``--smoothing-filter``): laplacian or taubin."""

# --- plan ----------------------------------------------------------------------------------------
VIEW_SAMPLES = 100
"""Cloud points GPG grows hands from per view (GPG's ``num_samples``): ``plan --num-samples``,
``GraspPlanner`` and every evaluation and training view (500–800 distinct hands on a 10 cm
object)."""
PLAN_TOP = 10
"""Grasps ``plan`` keeps, best first (``--top``)."""
PLAN_TABLE = "auto"
"""How ``plan`` finds the table: RANSAC on the view (``--table``)."""
