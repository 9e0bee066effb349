"""Depth noise of an active-stereo RGB-D camera (Intel RealSense D400 family).

What a D435/D415 depth image gets wrong, and how each effect is modelled here, in this order:

1. **Lateral jitter**: stereo matching blurs depth across a few pixels; every pixel takes the depth
   of a neighbour displaced by a Gaussian offset of ``lateral_px`` pixels (nearest pixel), in the
   manner of the ICL-NUIM Kinect model (Handa et al., ICRA 2014).
2. **Axial noise** grows with the square of the distance: stereo depth is z = f·B / d, so a
   disparity error of σ_d pixels gives σ_z = z² σ_d / (f B). Intel's tuning guide for the D400
   cameras (Grunnet-Jepsen et al., "Best-Known-Methods for Tuning Intel RealSense D400 Depth
   Cameras", 2019) states the RMS depth error in exactly this form with a subpixel RMS of about
   0.08 px for a well-textured scene. Here σ(z) = a + b z² with b = σ_d / (f B) from the camera's
   baseline and stereo focal length, and a small floor a (our choice, for texture and calibration
   effects the formula leaves out); ``noise_scale`` multiplies σ to model worse conditions.
3. **Invalid pixels** (depth 0, as the camera reports them): surfaces seen at more than
   ``max_incidence_deg`` from their normal (no stereo match on grazing surfaces); depth edges (a
   relative jump above ``edge_jump`` to a 4-neighbour, where stereo matching fails and "flying
   pixels" appear); points the second imager cannot see (the occlusion shadow beside foreground
   objects, computed by the renderer); a random ``dropout`` share; depth outside
   [min_range, max_range]. The minimum range is f·B / 126 (the D400's default disparity search
   range of 126 px), e.g. 0.18 m for the D435 at 848 × 480.
4. **Quantisation** to the depth unit (1 mm, the D400's default depth unit), as the 16-bit PNG
   stores it.

Stereo parameters: D435 baseline 50 mm, 87° horizontal depth field of view, 848 × 480 → f ≈ 447 px;
D415 baseline 55 mm, 65°, 1280 × 720 → f ≈ 1005 px (Intel D400 series datasheet, doc. 337029).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

import numpy as np

from grasptune import defaults
from grasptune.errors import GrasptuneError

#: The D400's default disparity search range, pixels: sets the minimum range f·B / 126.
DISPARITY_SEARCH_PX = 126.0

#: Depth unit of the PNG files, metres per count (millimetres).
DEPTH_UNIT = 0.001


@dataclass(frozen=True)
class SensorModel:
    """Parameters of the depth noise model (see the module docstring); lengths in metres.

    Attributes:
        name: preset name.
        baseline: stereo baseline B; the second imager sits at +B along the camera's x axis.
        stereo_focal_px: focal length f of the stereo imagers in their depth mode, pixels.
        subpixel_rms: disparity RMS error σ_d, pixels.
        noise_floor: the constant a of σ(z) = a + b z², metres.
        noise_scale: factor on σ (1 for the camera as specified).
        lateral_px: standard deviation of the lateral jitter, output-image pixels.
        max_incidence_deg: surfaces seen more obliquely than this are invalid.
        edge_jump: relative depth jump to a neighbour that invalidates a pixel.
        dropout: share of pixels randomly invalid.
        max_range: farthest valid depth, metres.
    """

    name: str
    baseline: float
    stereo_focal_px: float
    subpixel_rms: float
    noise_floor: float
    noise_scale: float = 1.0
    lateral_px: float = 0.5
    max_incidence_deg: float = 80.0
    edge_jump: float = 0.03
    dropout: float = 0.002
    max_range: float = 3.0

    def __post_init__(self) -> None:
        for key, value in asdict(self).items():
            if key != "name" and not (np.isfinite(value) and value >= 0):
                raise GrasptuneError(f"sensor model: {key} must be >= 0, got {value}")
        if not 0.0 <= self.dropout < 1.0:
            raise GrasptuneError(f"sensor model: dropout must be in [0, 1), got {self.dropout}")

    @property
    def b(self) -> float:
        """Quadratic coefficient of σ(z) = a + b z², 1/metre (σ_d / (f B))."""
        if self.baseline == 0 or self.stereo_focal_px == 0:
            return 0.0
        return self.subpixel_rms / (self.stereo_focal_px * self.baseline)

    @property
    def min_range(self) -> float:
        """Nearest valid depth, metres: f·B / 126 (the disparity search range)."""
        return self.stereo_focal_px * self.baseline / DISPARITY_SEARCH_PX

    def axial_sigma(self, depth: np.ndarray) -> np.ndarray:
        """σ(z) = noise_scale · (a + b z²): same shape as ``depth`` (metres), metres."""
        return self.noise_scale * (self.noise_floor + self.b * np.square(depth))

    def scaled(self, noise_scale: float) -> SensorModel:
        """The same camera with σ multiplied by ``noise_scale``."""
        return replace(self, noise_scale=float(noise_scale))

    def to_dict(self) -> dict:
        return {**asdict(self), "b_per_m": self.b, "min_range": self.min_range}


SENSORS = {
    "d435": SensorModel(
        "d435", baseline=0.050, stereo_focal_px=446.8, subpixel_rms=0.08, noise_floor=0.0002
    ),
    "d415": SensorModel(
        "d415", baseline=0.055, stereo_focal_px=1004.6, subpixel_rms=0.08, noise_floor=0.0002
    ),
    # Exact depth, quantised to 1 mm, nothing invalid but what is out of range.
    "ideal": SensorModel(
        "ideal",
        baseline=0.0,
        stereo_focal_px=0.0,
        subpixel_rms=0.0,
        noise_floor=0.0,
        lateral_px=0.0,
        max_incidence_deg=90.0,
        edge_jump=0.0,
        dropout=0.0,
    ),
}


def get_sensor(name: str, noise_scale: float = defaults.NOISE_SCALE) -> SensorModel:
    """A preset by name, with σ scaled by ``noise_scale``."""
    if name not in SENSORS:
        raise GrasptuneError(f"unknown sensor '{name}'; use one of: {', '.join(SENSORS)}")
    if not (np.isfinite(noise_scale) and 0.0 <= noise_scale <= 100.0):
        raise GrasptuneError(f"--noise-scale must be between 0 and 100, got {noise_scale:g}")
    return SENSORS[name].scaled(noise_scale)


def jitter_indices(height: int, width: int, sigma_px: float, rng: np.random.Generator):
    """Row and column each pixel takes its depth from: 2 × (H, W) int64 (nearest pixel)."""
    rows, cols = np.mgrid[0:height, 0:width]
    if sigma_px <= 0:
        return rows, cols
    rows = np.clip(np.rint(rows + rng.normal(0.0, sigma_px, rows.shape)), 0, height - 1)
    cols = np.clip(np.rint(cols + rng.normal(0.0, sigma_px, cols.shape)), 0, width - 1)
    return rows.astype(np.int64), cols.astype(np.int64)


def depth_edges(depth: np.ndarray, jump: float) -> np.ndarray:
    """Pixels with a relative depth jump above ``jump`` to a 4-neighbour: (H, W) bool.

    Args:
        depth: (H, W) float, metres, 0 or inf where nothing was hit (counts as a jump).
        jump: relative threshold; 0 disables the test.
    """
    if jump <= 0:
        return np.zeros(depth.shape, dtype=bool)
    z = np.where(np.isfinite(depth) & (depth > 0), depth, 1e6)
    edge = np.zeros(depth.shape, dtype=bool)
    for axis in (0, 1):
        diff = np.abs(np.diff(z, axis=axis)) > jump * np.minimum(
            np.delete(z, 0, axis=axis), np.delete(z, -1, axis=axis)
        )
        pad_lo = [(0, 0), (0, 0)]
        pad_hi = [(0, 0), (0, 0)]
        pad_lo[axis], pad_hi[axis] = (1, 0), (0, 1)
        edge |= np.pad(diff, pad_lo) | np.pad(diff, pad_hi)
    return edge


def corrupt_depth(
    depth: np.ndarray,
    cos_incidence: np.ndarray,
    stereo_visible: np.ndarray,
    sensor: SensorModel,
    rng: np.random.Generator,
) -> np.ndarray:
    """What the camera reports for a true depth image (module docstring, steps 1–4).

    Args:
        depth: (H, W) float, true depth along the optical axis, metres; inf where nothing is hit.
        cos_incidence: (H, W) float, |cos| of the angle between the viewing ray and the normal.
        stereo_visible: (H, W) bool, whether the second imager sees the same point.
        sensor: the noise model.
        rng: randomness for jitter, noise and dropout.

    Returns:
        (H, W) uint16 depth in millimetres, 0 where invalid.
    """
    height, width = depth.shape
    rows, cols = jitter_indices(height, width, sensor.lateral_px, rng)
    z = depth[rows, cols]
    cos_i = cos_incidence[rows, cols]
    visible = stereo_visible[rows, cols]
    invalid = ~np.isfinite(z) | ~visible | depth_edges(z, sensor.edge_jump)
    invalid |= cos_i < np.cos(np.deg2rad(sensor.max_incidence_deg)) - 1e-9
    if sensor.dropout > 0:
        invalid |= rng.random(z.shape) < sensor.dropout
    z = np.where(invalid, 0.0, z)
    noisy = z + sensor.axial_sigma(z) * rng.standard_normal(z.shape)
    invalid |= (noisy < sensor.min_range) | (noisy > sensor.max_range)
    counts = np.rint(noisy / DEPTH_UNIT)
    counts[invalid] = 0
    return np.clip(counts, 0, np.iinfo(np.uint16).max).astype(np.uint16)
