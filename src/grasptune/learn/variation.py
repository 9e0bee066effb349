"""Per-scene physics and sensing drawn from documented ranges around the nominal values.

A tabletop scene (an evaluation trial, or a training view whose candidates are executed) can be
run at nominal physics or with its physics drawn from ranges: the pads' friction, the object's
mass, the finger force cap, the camera's pose and the depth noise. Labels made at one friction
learn that friction; an evaluation run at the very physics the labels were made at could reward
a simulator artefact. So the training's table views draw from :data:`TRAINING`, and the
evaluation's headline setting (``evaluate --physics perturbed``) from the wider
:data:`PERTURBED`, whose friction and force extend beyond anything the training drew.

Nominal values: pad friction :data:`grasptune.sim.protocol.DEFAULT_FRICTION` (1.0), the
object's own mass, the protocol's force cap (25 N), the camera ranges of
:func:`grasptune.sensing.views.view_camera` aimed at the object's centre, the D435 noise model.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from grasptune.constants import PHYSICS_SETTINGS
from grasptune.errors import GrasptuneError
from grasptune.sensing.views import VIEW_DISTANCE, VIEW_ELEVATION_DEG
from grasptune.sim.protocol import DEFAULT_FRICTION
from grasptune.sim.tabletop import PhysicsDraw


@dataclass(frozen=True)
class SceneDraw:
    """The physics and sensing of one scene.

    Attributes:
        physics: friction, mass and force factors for the MuJoCo model (None: nominal).
        distance: (min, max) camera distance range, metres.
        elevation_deg: (min, max) camera elevation range, degrees.
        aim_offset: (3,) offset of the camera's look-at point from the object's centre, metres.
        noise_scale: factor on the sensor's depth noise.
    """

    physics: PhysicsDraw | None
    distance: tuple[float, float] = VIEW_DISTANCE
    elevation_deg: tuple[float, float] = VIEW_ELEVATION_DEG
    aim_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    noise_scale: float = 1.0

    def to_dict(self) -> dict:
        p = self.physics
        return {
            "friction": DEFAULT_FRICTION if p is None else p.friction,
            "mass_scale": 1.0 if p is None else p.mass_scale,
            "force_scale": 1.0 if p is None else p.force_scale,
            "aim_offset": [float(v) for v in self.aim_offset],
            "noise_scale": self.noise_scale,
        }


NOMINAL_DRAW = SceneDraw(None)


@dataclass(frozen=True)
class SceneRanges:
    """Uniform ranges from which :meth:`draw` takes one scene's physics and sensing.

    Attributes:
        friction: pad-object Coulomb friction.
        mass_scale, force_scale: factors on the object's mass and the force cap.
        distance, elevation_deg: camera distance (metres) and elevation (degrees) ranges.
        aim_offset: the camera's look-at point moves up to this far from the object's centre
            (uniform in a ball), metres.
        noise_scale: factor on the depth noise.
    """

    name: str
    friction: tuple[float, float]
    mass_scale: tuple[float, float] = (1.0, 1.0)
    force_scale: tuple[float, float] = (1.0, 1.0)
    distance: tuple[float, float] = VIEW_DISTANCE
    elevation_deg: tuple[float, float] = VIEW_ELEVATION_DEG
    aim_offset: float = 0.0
    noise_scale: tuple[float, float] = (1.0, 1.0)

    def draw(self, rng: np.random.Generator) -> SceneDraw:
        """One scene's draw (always the same number of draws from ``rng``)."""
        friction = rng.uniform(*self.friction)
        mass = rng.uniform(*self.mass_scale)
        force = rng.uniform(*self.force_scale)
        direction = rng.normal(size=3)
        direction /= max(np.linalg.norm(direction), 1e-12)
        offset = direction * self.aim_offset * rng.uniform() ** (1 / 3)
        noise = rng.uniform(*self.noise_scale)
        return SceneDraw(
            PhysicsDraw(float(friction), float(mass), float(force)),
            self.distance,
            self.elevation_deg,
            (float(offset[0]), float(offset[1]), float(offset[2])),
            float(noise),
        )

    def to_dict(self) -> dict:
        return {k: v for k, v in self.__dict__.items()}


PERTURBED = SceneRanges(
    name="perturbed",
    friction=(0.4, 1.2),
    mass_scale=(0.8, 1.2),
    force_scale=(0.8, 1.2),
    distance=(0.4, 0.8),
    elevation_deg=(30.0, 70.0),
    aim_offset=0.02,
    noise_scale=(1.0, 2.0),
)
"""The evaluation's perturbed physics: pad friction 0.4–1.2, mass ±20 %, force cap 20–30 N,
the camera 0.4–0.8 m away at 30–70° and aimed up to 2 cm off the object, depth noise 1–2×."""

TRAINING = SceneRanges(name="training", friction=(0.5, 1.0), mass_scale=(0.9, 1.1))
"""The training views' physics: pad friction 0.5–1.0, mass ±10 %, nominal force and sensing."""


def evaluation_draw(setting: str, seed: int, trial: int) -> SceneDraw:
    """Trial ``trial``'s draw under ``setting`` (nominal or perturbed), seeded by (seed, trial).

    The draw has its own random stream, so the trial's pose, view and candidates are drawn from
    the same numbers under either setting and for every model.
    """
    if setting not in PHYSICS_SETTINGS:
        raise GrasptuneError(
            f"physics must be one of {', '.join(PHYSICS_SETTINGS)}, got {setting!r}"
        )
    if setting == "nominal":
        return NOMINAL_DRAW
    return PERTURBED.draw(np.random.default_rng([seed, trial, 7]))


def further_draw(seed: int, trial: int, number: int) -> SceneDraw:
    """Further draw ``number`` (from 0) of trial ``trial``'s physics from the perturbed ranges,
    seeded by (seed, trial, 101 + number): the streams of ``evaluate --ceiling-draws``, none of
    them the trial's own (:func:`evaluation_draw`)."""
    return PERTURBED.draw(np.random.default_rng([seed, trial, 101 + number]))
