"""The run folder of ``grasptune run`` and its ``summary.json`` (the contract ``report`` reads).

```
runs/drill/
  run.json                 state: per stage its input key, outputs and their sha256 (resume)
  summary.json             what the run measured (below); rewritten after every stage
  report.html              self-contained report (``grasptune report runs/drill/``)
  drill.obj                only when the input was a capture folder: the reconstruction,
  drill.reconstruction.json    with its sidecar and the surface the cameras observed
  drill.observed.npz
  drill.h5                 generate (orientation method) + simulate (/scores/sim/<protocol>)
  drill_antipodal.h5       the antipodal baseline, same grasp count (timings to compare)
  drill.pt                 the fine-tuned model
  evaluation.json          paired trials of the base and the fine-tuned model
```

``summary.json`` (``SUMMARY_VERSION`` 1); every path is relative to the run folder, and a stage
that has not run yet is absent from ``stages`` and leaves its fields ``null``:

```
{
  "summary_version": 1,
  "object": "drill",                      # the input's stem
  "input": {"path": "...", "kind": "mesh" | "captures", "sha256": "..."},
  "gripper": "franka",
  "code_version": "...", "updated": "2026-12-16T12:00:00+00:00",   # when summary.json was written
  "settings": {...},                      # the run's options (RunConfig)
  "files": {"dataset": "drill.h5", "baseline": "drill_antipodal.h5" | null,
            "model": "drill.pt", "base_model": "/abs/path/base.pt", "evaluation":
            "evaluation.json", "mesh": "drill.obj" (captures) | null, "report": "report.html"},
  "stages": {"<name>": {"wall_s": s, "status": "ran" | "skipped", ...}, ...},
                                          # names in STAGES order; wall_s of a skipped stage is
                                          # that of the run that made its outputs
  "num_grasps": int,                      # grasps in the dataset
  "funnel": {"tried": n, "removed": {"<filter>": n, ...}, "distinct": n, "kept": n},
  "baseline": {"num_grasps": n, "wall_s": s, "sample_s": s, "funnel": {...}} | null,
  "generate": {"wall_s": s, "sample_s": s},
  "sim": {"group": "lift_turn_25N_<hash>", "trials": n, "held": n, "outcomes": {"held": n, ...}},
  "held_rate": 0-1,
  "training": {"epochs": n, "wall_s": s, "history": [per-epoch metrics]},
  "evaluation": {"trials": n, "seed": s, "base_model": "...",
                 "before": {trials, successes, success_rate, ci95, reasons, seconds},
                 "after": {...}},
  "success_before": 0-1, "success_after": 0-1,
  "wall_s": s                             # this invocation of run, all stages
}
```
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

SUMMARY_VERSION = 1
STATE_VERSION = 1

STAGES = ("reconstruct", "generate", "baseline", "simulate", "finetune", "evaluate", "report")
"""Stage names in execution order (``reconstruct`` only for a capture folder)."""


@dataclass(frozen=True)
class RunLayout:
    """File names of one run folder.

    Attributes:
        root: the run folder.
        name: the object's name (the input's stem), used for every file.
    """

    root: Path
    name: str

    @property
    def state(self) -> Path:
        return self.root / "run.json"

    @property
    def summary(self) -> Path:
        return self.root / "summary.json"

    @property
    def report(self) -> Path:
        return self.root / "report.html"

    @property
    def mesh(self) -> Path:
        """The reconstructed mesh (capture input only)."""
        return self.root / f"{self.name}.obj"

    @property
    def dataset(self) -> Path:
        return self.root / f"{self.name}.h5"

    @property
    def baseline(self) -> Path:
        return self.root / f"{self.name}_antipodal.h5"

    @property
    def model(self) -> Path:
        return self.root / f"{self.name}.pt"

    @property
    def evaluation(self) -> Path:
        return self.root / "evaluation.json"

    def relative(self, path: Path) -> str:
        """``path`` relative to the run folder (as ``summary.json`` stores it)."""
        return str(Path(path).relative_to(self.root))
