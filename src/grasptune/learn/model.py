"""A PointNet grasp-quality classifier in the PointNetGPD design, and its checkpoint files.

Input: the closing region of a grasp, ``(B, P, 3)`` float32 points in metres in the grasp frame
(``DESIGN.md``: x approach, y closing, z along the finger width), P = 750 by default as
PointNetGPD. Output: logits over the grasp classes of :mod:`grasptune.learn.labels`.

Layout as PointNetGPD's ``pointnet.py`` classifier: a shared per-point MLP with batch norm, a
max-pool over the points, then fully connected layers with batch norm and dropout. Refinements,
measured on this project's 2-core CPU:

* the object's centroid as a second input (``centroid_input``, on in models trained now): the
  mean of the object's points that the camera sees, in the grasp frame, ``(B, 3)`` metres,
  through a small layer and joined to the max-pooled features. The closing region shows only the
  few centimetres between the pads, so a grasp at the end of a hammer's handle and one next to
  its head look alike, and so does a hand whose far finger enters the hidden side of a box. Both
  fail in simulation (``dropped``, ``blocked``), and what tells them apart is where the grasp
  sits on the object (what the input buys: ``docs/learning.md``);
* per-point widths 64-128-256 instead of 64-128-1024 and a 256-128 head instead of 512-256: with
  PointNetGPD's widths and layers the classifier trained 39 examples/s against 241/s for ours
  (P = 750, batch 64, 2 threads; ``benchmarks/learning.py``), and the model is
  0.15 M parameters (0.6 MB) instead of 0.8 M, so it ships with the package;
* no input transform network (STN3d): the points already arrive in the canonical grasp frame, so
  there is no pose for it to undo;
* the points are divided by ``input_scale`` (4 cm, about half the opening) before the first
  layer. In metres the first layer's outputs have a variance near 1e-4, and batch norm's running
  variance starts at 1 and forgets it by 10 % a step: after the ~30 steps of a short fine-tune it
  still carried 4 % of that start, 400× the real variance, and the model in eval mode predicted
  one class. Scaled, the start is of the right size;
* the per-point layers are ``Linear`` on ``(B·P, C)`` rows, the same arithmetic as PointNetGPD's
  1×1 ``Conv1d``, which ran 1.1–1.9× faster on this CPU (``benchmarks/learning.py``).
"""

from __future__ import annotations

import io
import zipfile
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from grasptune import defaults
from grasptune.errors import GrasptuneError

CHECKPOINT_FORMAT = 1
"""Version of the model file layout written by :func:`save_model`."""


@dataclass(frozen=True)
class ModelConfig:
    """Network shape.

    Attributes:
        num_points: P, closing-region points per grasp the network is fed.
        point_widths: widths of the shared per-point layers.
        head_widths: widths of the fully connected layers after the max-pool.
        num_classes: grasp classes (3: bad, mid, good).
        dropout: dropout before the last layer, as PointNetGPD (0.3 there too).
        input_scale: metres per network unit of the input points (and of the centroid).
        centroid_input: the network also takes the object's visible centroid in the grasp frame
            (False: PointNetGPD's input, the closing region only; model files written before
            this input existed load as False).
        centroid_width: width of the layer the centroid goes through.
        gravity_input: the centroid layer also takes the direction of gravity in the grasp
            frame (a unit vector; zeros where unknown, as for free-floating dataset grasps):
            the weight's torque about the closing axis, what drops a grasp off the centroid,
            depends on it (:func:`add_gravity_input`).
    """

    num_points: int = 750
    point_widths: tuple[int, ...] = (64, 128, 256)
    head_widths: tuple[int, ...] = (256, 128)
    num_classes: int = 3
    dropout: float = 0.3
    input_scale: float = 0.04
    centroid_input: bool = defaults.CENTROID_INPUT
    centroid_width: int = 32
    gravity_input: bool = False

    def __post_init__(self) -> None:
        if self.num_points < 16:
            raise GrasptuneError(f"num_points must be at least 16, got {self.num_points}")
        if not self.point_widths or min(self.point_widths) < 1 or min(self.head_widths) < 1:
            raise GrasptuneError("layer widths must be positive")
        if self.num_classes < 2:
            raise GrasptuneError(f"num_classes must be at least 2, got {self.num_classes}")
        if not self.input_scale > 0:
            raise GrasptuneError(f"input_scale must be positive, got {self.input_scale}")
        if self.centroid_width < 1:
            raise GrasptuneError(f"centroid_width must be positive, got {self.centroid_width}")
        if not 0.0 <= self.dropout < 1.0:
            raise GrasptuneError(f"dropout must be in [0, 1), got {self.dropout}")

    @staticmethod
    def from_dict(data: dict) -> ModelConfig:
        return ModelConfig(
            num_points=int(data["num_points"]),
            point_widths=tuple(int(w) for w in data["point_widths"]),
            head_widths=tuple(int(w) for w in data["head_widths"]),
            num_classes=int(data["num_classes"]),
            dropout=float(data["dropout"]),
            input_scale=float(data["input_scale"]),
            centroid_input=bool(data.get("centroid_input", False)),
            centroid_width=int(data.get("centroid_width", 32)),
            gravity_input=bool(data.get("gravity_input", False)),
        )


def build_model(config: ModelConfig):
    """A fresh :class:`GraspPointNet` (``torch.nn.Module``)."""
    import torch
    from torch import nn

    class GraspPointNet(nn.Module):
        """PointNet classifier: ``forward(points (B, P, 3), centroids (B, 3) | None)`` gives
        logits (B, num_classes); ``centroids`` is required when ``config.centroid_input``."""

        def __init__(self, cfg: ModelConfig):
            super().__init__()
            self.config = cfg
            self.point_layers = nn.ModuleList()
            self.point_norms = nn.ModuleList()
            width = 3
            for w in cfg.point_widths:
                self.point_layers.append(nn.Linear(width, w))
                self.point_norms.append(nn.BatchNorm1d(w))
                width = w
            self.centroid_layer = None
            if cfg.centroid_input:
                self.centroid_layer = nn.Sequential(
                    nn.Linear(context_width(cfg), cfg.centroid_width),
                    nn.BatchNorm1d(cfg.centroid_width),
                    nn.ReLU(),
                )
                width += cfg.centroid_width
            head: list[nn.Module] = []
            for i, w in enumerate(cfg.head_widths):
                head += [nn.Linear(width, w), nn.BatchNorm1d(w), nn.ReLU()]
                if i == len(cfg.head_widths) - 1 and cfg.dropout > 0:
                    head.append(nn.Dropout(cfg.dropout))
                width = w
            head.append(nn.Linear(width, cfg.num_classes))
            self.head = nn.Sequential(*head)

        def forward(
            self, points: torch.Tensor, centroids: torch.Tensor | None = None
        ) -> torch.Tensor:
            batch, count, _ = points.shape
            x = points.reshape(batch * count, 3) / self.config.input_scale
            for layer, norm in zip(self.point_layers, self.point_norms):
                x = torch.relu(norm(layer(x)))
            features = x.reshape(batch, count, -1).amax(dim=1)  # (B, C) max-pool over points
            if self.centroid_layer is not None:
                if centroids is None:
                    raise GrasptuneError("this model also needs each grasp's object centroid")
                inputs = centroids[:, :3] / self.config.input_scale
                if self.config.gravity_input:
                    inputs = torch.cat([inputs, centroids[:, 3:6]], dim=1)
                context = self.centroid_layer(inputs)
                features = torch.cat([features, context], dim=1)
            return self.head(features)

    return GraspPointNet(config)


CONTEXT_WIDTH = 6
"""Columns of a grasp's context as examples carry it: the visible centroid (3, metres), then the
direction of gravity (3, zeros where unknown), both in the grasp frame."""


def context_width(config: ModelConfig) -> int:
    """Columns of the context a model takes per grasp: the centroid (3), then gravity (3)."""
    return CONTEXT_WIDTH if config.gravity_input else 3


def with_context_width(centroids: np.ndarray, width: int = CONTEXT_WIDTH) -> np.ndarray:
    """(N, 3) centroids (or (N, ≥ width) contexts) as float32 contexts of at least ``width``
    columns, gravity zero where missing."""
    centroids = np.asarray(centroids, dtype=np.float32)
    missing = width - centroids.shape[1]
    if missing <= 0:
        return centroids
    return np.concatenate([centroids, np.zeros((len(centroids), missing), np.float32)], axis=1)


def add_gravity_input(model):
    """``model`` with the gravity input added (:attr:`ModelConfig.gravity_input`), its weights
    zero: the new model scores every grasp exactly as ``model`` does until trained."""
    import torch

    if model.config.gravity_input:
        return model
    if not model.config.centroid_input:
        raise GrasptuneError("the gravity input joins the centroid input, which this model lacks")
    grown = build_model(replace(model.config, gravity_input=True))
    state = model.state_dict()
    weight = state["centroid_layer.0.weight"]
    state["centroid_layer.0.weight"] = torch.cat([weight, torch.zeros_like(weight)], dim=1)
    grown.load_state_dict(state)
    grown.train(model.training)
    return grown


def count_parameters(model) -> int:
    return int(sum(p.numel() for p in model.parameters()))


def save_model(path: str | Path, model, meta: dict[str, Any], extra: dict | None = None) -> None:
    """Write a model file atomically (temporary file renamed into place).

    Args:
        path: the ``.pt`` file.
        model: a :class:`GraspPointNet`.
        meta: JSON-like description (labels, training data, history, versions).
        extra: further arrays to keep in the file (e.g. the replay set): numpy arrays, in
            nested dicts and lists, are written as tensors and read back as arrays.
    """
    import torch

    path = Path(path)
    state = {k: v.detach().cpu() for k, v in model.state_dict().items()}
    if not _finite(state):
        raise GrasptuneError(
            f"the model for {path} holds non-finite weights (NaN or infinity); nothing was "
            "written (lower the learning rate, or check the datasets for damaged values)"
        )
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {
        "format": CHECKPOINT_FORMAT,
        "config": asdict(model.config),
        "state_dict": state,
        "meta": meta,
        "extra": _arrays_as_tensors(extra or {}),
    }
    buffer = io.BytesIO()
    torch.save(payload, buffer)
    try:  # what load_model can read back: tensors, plain values, numpy arrays
        buffer.seek(0)
        with torch.serialization.safe_globals(_safe_globals()):
            torch.load(buffer, map_location="cpu", weights_only=True)
    except Exception as error:
        raise ValueError(f"model metadata must be plain values and arrays: {error}") from None
    from grasptune.io.dataset import atomic_path

    with atomic_path(path) as tmp:  # the usual permissions, and no partial file on failure
        tmp.write_bytes(buffer.getvalue())


@dataclass
class LoadedModel:
    """A model file's content: the network (eval mode), its description and extras."""

    model: Any
    meta: dict[str, Any]
    extra: dict[str, Any]
    path: Path


def _safe_globals() -> list:
    """What a model file may hold besides tensors and plain Python values: numpy arrays (the
    replay set) and torch's version string (``meta["versions"]`` of files written before it was
    stored as a plain ``str``). None of them runs code when unpickled."""
    import numpy._core.multiarray as multiarray
    from torch.torch_version import TorchVersion

    return [
        np.ndarray,
        np.dtype,
        *(type(np.dtype(code)) for code in "?bBhHiIlLqQefdgFDG"),
        multiarray._reconstruct,
        (multiarray._reconstruct, "numpy.core.multiarray._reconstruct"),  # numpy 1 pickles
        TorchVersion,
    ]


def safe_load(path: str | Path) -> Any:
    """``torch.load`` restricted to tensors, plain values and :func:`_safe_globals`.

    A ``.pt`` file is a pickle, and an unrestricted ``torch.load`` runs whatever code the file
    names: this refuses any other object before it is built (``weights_only=True``), so a crafted
    file given to ``--model`` or ``--base`` runs nothing. Raises the ``pickle.UnpicklingError``
    or ``RuntimeError`` torch raises for a refused or unreadable file.
    """
    import torch

    with torch.serialization.safe_globals(_safe_globals()):
        return torch.load(path, map_location="cpu", weights_only=True)


def load_model(path: str | Path) -> LoadedModel:
    """Read a file written by :func:`save_model`; clear errors for anything else.

    Only tensors, plain values and numpy arrays are read (:func:`safe_load`); a file holding
    other objects is refused with one line, before any of them is built.
    """
    import pickle

    path = Path(path)
    if not path.is_file():
        raise GrasptuneError(f"model file {path} does not exist")
    if not zipfile.is_zipfile(path):  # torch.save's format, which every model file has
        raise GrasptuneError(
            f"{path} is not a grasptune model file (not a PyTorch file: give a .pt written by "
            "grasptune train or finetune)"
        )
    try:
        payload = safe_load(path)
    except pickle.UnpicklingError as error:
        refused = str(error).split("WeightsUnpickler error:")[-1].strip().splitlines()
        reason = refused[0] if refused else "objects other than weights"
        raise GrasptuneError(
            f"{path} is not a grasptune model file: it holds objects a model file may not "
            f"({reason.rstrip('.')}); grasptune reads only weights, numbers, text and arrays"
        ) from None
    except Exception as error:  # any other unpickling failure: not a model file
        first = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
        raise GrasptuneError(f"{path} is not a grasptune model file ({first})") from None
    if not isinstance(payload, dict) or payload.get("format") != CHECKPOINT_FORMAT:
        raise GrasptuneError(
            f"{path} is not a grasptune model file (format {CHECKPOINT_FORMAT} expected)"
        )
    try:
        model = build_model(ModelConfig.from_dict(payload["config"]))
        model.load_state_dict(payload["state_dict"])
    except (RuntimeError, KeyError, TypeError, ValueError) as error:
        first = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
        raise GrasptuneError(f"{path}: weights do not match the stored shape ({first})") from None
    if not _finite(payload["state_dict"]):
        raise GrasptuneError(f"{path} holds non-finite weights (NaN or infinity); retrain it")
    model.eval()
    extra = _tensors_as_arrays(payload.get("extra", {}))
    return LoadedModel(model, payload.get("meta", {}), extra, path)


def _map_leaves(value: Any, leaf: Callable[[Any], Any]) -> Any:
    """``value`` with ``leaf`` applied to everything that is not a dict or a list in it."""
    if isinstance(value, dict):
        return {k: _map_leaves(v, leaf) for k, v in value.items()}
    if isinstance(value, list):
        return [_map_leaves(v, leaf) for v in value]
    return leaf(value)


def _arrays_as_tensors(value: Any) -> Any:
    """``value`` with every numpy array (in nested dicts and lists) as a CPU tensor.

    torch writes a tensor's bytes as they are, but pickles an array's bytes with protocol 2,
    which stores each byte above 127 in two: an 8-bit replay set took 1.7× its size on disk.
    """
    import torch

    return _map_leaves(
        value,
        lambda v: torch.from_numpy(np.ascontiguousarray(v)) if isinstance(v, np.ndarray) else v,
    )


def _tensors_as_arrays(value: Any) -> Any:
    """The inverse of :func:`_arrays_as_tensors`: a model file's extras hold numpy arrays (files
    written with arrays read the same)."""
    import torch

    return _map_leaves(value, lambda v: v.numpy() if isinstance(v, torch.Tensor) else v)


def _finite(state_dict: dict) -> bool:
    """Whether every floating-point tensor of a state dict is finite."""
    import torch

    return all(
        bool(torch.isfinite(t).all())
        for t in state_dict.values()
        if isinstance(t, torch.Tensor) and t.is_floating_point()
    )


def resample_points(points: np.ndarray, num_points: int, rng: np.random.Generator) -> np.ndarray:
    """Resample closing regions to ``num_points`` (without replacement when possible).

    Args:
        points: (M, Q, 3) float, grasp frame.
        num_points: P wanted.
        rng: draws the resampling.

    Returns:
        (M, P, 3) float32.
    """
    m, q, _ = points.shape
    if q == num_points:
        return points.astype(np.float32, copy=False)
    if q > num_points:
        index = np.argsort(rng.random((m, q)), axis=1)[:, :num_points]
    else:
        index = rng.integers(0, q, size=(m, num_points))
        index[:, :q] = np.arange(q)
    return np.take_along_axis(points, index[..., None], axis=1).astype(np.float32)


def default_model_path() -> Path:
    """The base model shipped with the package."""
    return Path(str(resources.files("grasptune") / "models" / "base.pt"))


def load_default_or(path: str | Path | None) -> LoadedModel:
    """The model at ``path``, or the shipped base model when ``path`` is None."""
    if path is None:
        default = default_model_path()
        if not default.is_file():
            raise GrasptuneError(
                f"the shipped base model {default} is missing; reinstall grasptune or pass a model"
            )
        return load_model(default)
    return load_model(path)


def predict_probabilities(
    model, points: np.ndarray, centroids: np.ndarray | None = None, batch: int = 512
) -> np.ndarray:
    """Class probabilities of closing regions.

    Args:
        model: a :class:`~grasptune.learn.model.GraspPointNet`.
        points: (M, P, 3) float, metres, grasp frame.
        centroids: (M, 3) float, metres, the object's visible centroid in each grasp frame
            (needed when the model takes it, ignored otherwise).
        batch: regions per forward pass.

    Returns:
        (M, num_classes) float64.
    """
    import torch

    model.eval()
    out = []
    with torch.no_grad():
        for start in range(0, len(points), batch):
            x = torch.from_numpy(np.ascontiguousarray(points[start : start + batch], np.float32))
            c = centroid_tensor(model, centroids, slice(start, start + batch))
            out.append(torch.softmax(model(x, c), dim=1).double().numpy())
    if not out:
        return np.zeros((0, model.config.num_classes))
    return np.concatenate(out)


def centroid_tensor(model, centroids: np.ndarray | None, index):
    """The rows ``index`` of (N, 3) centroids, or (N, 6) centroids and gravity directions, as
    the context tensor ``model`` takes (:func:`context_width` columns; a missing gravity is
    zero); None for a model without the input, or when none were given (the model then refuses
    to run)."""
    import torch

    if not model.config.centroid_input or centroids is None:
        return None
    width = context_width(model.config)
    rows = with_context_width(centroids[index], width)[:, :width]
    return torch.from_numpy(np.ascontiguousarray(rows))
