"""Constants shared by every stage, each with its source or derivation.

All quantities are SI: metres, radians, kilograms, newtons, seconds. The defaults a user can
set (grasp count, spacing, region points, ...) are in :mod:`grasptune.defaults`.
"""

import numpy as np

#: Version of the HDF5 dataset layout written by :mod:`grasptune.io.dataset`.
SCHEMA_VERSION = 2
"""2: contacts where the pads first touch, normals from the surrounding surface, and the
contact model's fields (:mod:`grasptune.io.dataset`); 1 (still read): centre-line contacts with
their triangles' normals."""

#: Contact normals are the mean surface normal within this radius, metres
#: (:mod:`grasptune.geometry.normals`): about a ninth of an 18 mm pad, wider than the 1-3 mm
#: triangles of a scan, narrower than the features a pad can feel.
CONTACT_NORMAL_RADIUS = 0.002

#: Points within this distance of a pad's first contact form its contact patch, metres
#: (:mod:`grasptune.geometry.pads`): about the give of a rubber pad under the closing force.
PAD_CONTACT_DEPTH = 0.0005

#: Contact models of ``generate`` (``--contacts``).
CONTACT_MODELS = ("pads", "centre-line")

#: An object's mass, kg: the range a dataset stores (``--mass``).
MASS_RANGE = (1e-4, 100.0)

#: The lightest object the trial's physics resolves, kg: below a few grams, against fingers of
#: 30 g and a 0.7 kg hand, a box's held share falls with its mass and its trials turn unstable
#: or never stall, though a lighter box is no harder to hold (a scratch sweep of 0.1-50 g; the
#: refusal is tested in ``tests/test_sim.py``).
MIN_SIMULATED_MASS = 0.005

#: Densities a mass may imply, kg/m^3 (``--density`` too): lighter than air, or denser than
#: any metal (osmium: 22,600), is a mass in other units or a mesh of another size.
DENSITY_RANGE = (1.0, 25_000.0)

#: Units a mesh file can be read in (``--units``): detected by size (metres or millimetres),
#: metres, centimetres, millimetres.
MESH_UNITS = ("auto", "m", "cm", "mm")

#: Metres per unit of each of :data:`MESH_UNITS` but ``auto``.
UNIT_SCALES = {"m": 1.0, "cm": 0.01, "mm": 0.001}

#: PointNetGPD's friction sweep (dex-net ``generate-dataset-canny.py``): a grasp's label is the
#: smallest of these at which it is force-closed; not force-closed at 2.0 means discarded.
POINTNETGPD_FRICTION_SWEEP = np.array([0.4, 0.45, 0.5, 0.8, 1.2, 1.6, 2.0])

#: GraspNet-1Billion's friction list (graspnetAPI); training score = 1.1 - mu, -1 when none.
GRASPNET_FRICTION_SWEEP = np.array([0.2, 0.4, 0.6, 0.8, 1.0, 1.2])

#: Largest friction coefficient that is labelled: grasps that need more are not force-closed.
MAX_LABELLED_FRICTION = float(POINTNETGPD_FRICTION_SWEEP.max())

#: Dex-Net's antipodal sampler draws closing axes inside a friction cone of this coefficient
#: (dex-net ``test/config.yaml``: ``sampling_friction_coef: 2.0``).
DEXNET_SAMPLING_FRICTION = 2.0

#: Dex-Net tries these approach angles about the closing axis: -90 to 90 degrees, 30 degree steps.
DEXNET_APPROACH_ANGLES = np.deg2rad(np.arange(-90.0, 91.0, 30.0))

#: Dex-Net's minimum distance between the two contacts (``min_contact_dist: 0.0025``).
DEXNET_MIN_CONTACT_DISTANCE = 0.0025

#: A mesh whose bounding-box diagonal exceeds this is taken to be in millimetres: a hand-held
#: object is well under a metre across, and 3 m would be a 3 mm object read as metres * 1000.
MILLIMETRE_DIAGONAL_THRESHOLD = 3.0

PHYSICS_SETTINGS = ("perturbed", "nominal")
"""The evaluation's physics (:mod:`grasptune.learn.variation`): drawn per trial from ranges
around the nominal values, or the nominal values themselves."""

MAX_TRIALS = 10_000
"""Most evaluation trials per object ``evaluate`` and ``run`` accept: at about a second per trial
on two cores, 10,000 trials take hours; a larger count is a typing slip, refused at once."""

#: Pre-grasp stand-off along the grasp frame's −x, metres: as GPD / PointNetGPD's executions do,
#: the open hand starts 10 cm back and moves in along the approach axis.
APPROACH_DISTANCE = 0.10

MAX_APPROACH_VIEW_ANGLE = float(np.deg2rad(80.0))
"""Largest angle between a hand's approach and the camera's viewing direction at the grasp,
radians: the online sampler and the training views both keep only hands that come in from the
camera's side."""
