"""What a run folder has finished: ``run.json``, the record that makes ``grasptune run`` resumable.

Every stage that finishes records its *input key* (a hash of its settings, the code version and
the sha256 of the files it read), the files it wrote, and a small result (the summary's part
of that stage). The file table holds the sha256 each file had when the last stage that wrote it
finished (``simulate`` adds a group to the dataset ``generate`` wrote, so both list it). A stage
is up to date when its key is unchanged and every output is still there with that sha256; a
stage whose inputs changed (another object, other settings, a re-run upstream stage) runs again,
and so does everything after it, since their keys contain the new files' hashes.

``run.json`` is rewritten atomically after every stage, so an interruption loses at most the
stage in progress (and that stage's own checkpoint, where it has one, keeps its finished work).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from grasptune.errors import GrasptuneError
from grasptune.io.hashing import code_version, file_sha256
from grasptune.workflow.layout import STATE_VERSION


def stage_key(payload: dict[str, Any]) -> str:
    """Hash of a stage's inputs (settings, versions, input files' sha256), JSON-serialisable."""
    text = json.dumps(payload, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def write_json_atomic(path: Path, data: dict[str, Any], indent: int = 2) -> None:
    """Write ``data`` as JSON through :func:`grasptune.io.dataset.atomic_path`."""
    from grasptune.io.dataset import atomic_path

    try:
        with atomic_path(path) as tmp:
            tmp.write_text(json.dumps(data, indent=indent) + "\n")
    except OSError as exc:
        raise GrasptuneError(f"cannot write {path}: {exc.strerror or exc}") from None


@dataclass
class StageRecord:
    """One finished stage.

    Attributes:
        key: the stage's input key when it ran.
        outputs: files it wrote, relative to the run folder → their sha256 when it finished
            (what the next stage read, even after a later stage changed the file).
        wall_s: seconds the stage took when it ran.
        result: its part of the summary (JSON-serialisable).
        code_version: grasptune's :func:`~grasptune.io.hashing.code_version` when it ran
            ("" in states written before it was recorded).
    """

    key: str
    outputs: dict[str, str]
    wall_s: float
    result: dict[str, Any] = field(default_factory=dict)
    code_version: str = ""


@dataclass
class RunState:
    """The contents of ``run.json``: finished stages and the files' hashes."""

    path: Path
    stages: dict[str, StageRecord] = field(default_factory=dict)
    files: dict[str, str] = field(default_factory=dict)

    @classmethod
    def load(cls, path: Path) -> RunState:
        """Read ``run.json``; a missing file is an empty state, a broken one a clear error."""
        if not path.exists():
            return cls(path)
        try:
            data = json.loads(path.read_text())
            if data.get("state_version") != STATE_VERSION:
                raise ValueError(f"state_version {data.get('state_version')!r}")
            known = {f.name for f in fields(StageRecord)}  # later versions may add fields
            stages = {
                name: StageRecord(**{k: v for k, v in rec.items() if k in known})
                for name, rec in data["stages"].items()
            }
            if not all(isinstance(rec.outputs, dict) for rec in stages.values()):
                raise ValueError("outputs must map files to hashes")
            files = {str(k): str(v) for k, v in data["files"].items()}
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
            raise GrasptuneError(
                f"{path} is not a grasptune run state ({exc}); remove it to start the run afresh"
            ) from None
        return cls(path, stages, files)

    def save(self) -> None:
        data = {
            "state_version": STATE_VERSION,
            "stages": {name: asdict(rec) for name, rec in self.stages.items()},
            "files": self.files,
        }
        write_json_atomic(self.path, data)

    def up_to_date(self, name: str, key: str) -> bool:
        """Whether stage ``name`` ran with ``key`` and its outputs are still as it left them."""
        record = self.stages.get(name)
        if record is None or record.key != key:
            return False
        root = self.path.parent
        for rel in record.outputs:
            path = root / rel
            if not path.is_file() or self.files.get(rel) != file_sha256(path):
                return False
        return True

    def redo_reason(self, name: str, key: str) -> str | None:
        """Why stage ``name``, which ran before, is not :meth:`up_to_date` with ``key``: its
        outputs changed, grasptune's code changed, or its settings or inputs did (None when it
        never ran or is up to date)."""
        record = self.stages.get(name)
        if record is None or self.up_to_date(name, key):
            return None
        if record.key == key:
            return "a file it wrote was changed or removed"
        if not record.code_version:
            return (
                "its settings, inputs or grasptune's code changed (it ran before grasptune "
                "recorded its code version)"
            )
        if record.code_version != code_version():
            return (
                f"grasptune's code changed since it ran ({record.code_version} → {code_version()})"
            )
        return "its settings or inputs changed"

    def finish(self, name: str, key: str, outputs: list[str], wall_s: float, result: dict) -> None:
        """Record a finished stage and the current hashes of its outputs, and save."""
        root = self.path.parent
        hashes = {rel: file_sha256(root / rel) for rel in outputs}
        self.files.update(hashes)
        self.stages[name] = StageRecord(key, hashes, float(wall_s), dict(result), code_version())
        self.save()

    def forget(self, name: str) -> None:
        """Drop a stage's record (it is about to be redone)."""
        if self.stages.pop(name, None) is not None:
            self.save()

    def output_sha(self, stage: str, rel: str) -> str:
        """sha256 of ``rel`` as stage ``stage`` left it (the input key of the stages after it)."""
        try:
            return self.stages[stage].outputs[rel]
        except KeyError:
            raise GrasptuneError(f"internal: stage {stage} has not written {rel}") from None
