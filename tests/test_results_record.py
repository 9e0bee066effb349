"""benchmarks/record.py: the benchmarks rewrite their own blocks of benchmarks/RESULTS.md, and
nothing else of it; every benchmark of ``make bench`` records one, and RESULTS.md holds its
markers. No benchmark runs here."""

from __future__ import annotations

import ast
import importlib.util
import re
import shlex
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
BENCHMARKS = REPO / "benchmarks"
RESULTS = BENCHMARKS / "RESULTS.md"

#: The blocks each benchmark script writes by default (run.py: ``run``, or ``run_captures`` with
#: ``--captures``). reconstruction.py is not in ``make bench`` but records its block too.
BLOCKS = {
    "generation": ("generation",),
    "simulation": ("simulation",),
    "learning": ("learning",),
    "tabletop": ("tabletop",),
    "plan": ("plan",),
    "finetune": ("finetune",),
    "sim_transfer": ("sim_transfer",),
    "run": ("run", "run_captures"),
    "reconstruction": ("reconstruction",),
    "first_run": ("first_run",),
    "batch": ("batch",),
    "sim_speed": ("sim_speed",),
    "contacts": ("contacts",),
}


def _load_record():
    """benchmarks/record.py by path (benchmarks/ is not a package)."""
    spec = importlib.util.spec_from_file_location("benchmarks_record", BENCHMARKS / "record.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up while the class is made
    spec.loader.exec_module(module)
    return module


record = _load_record()

HAND_BEFORE = (
    "# Results\n\nHand-written intro, with trailing spaces   \nand ünïcode: μ ≤ 2 → 5 %.\n\n"
)
HAND_BETWEEN = "\n\nCommentary of A (a `<!-- generated: a -->` mention in prose is no marker).\n\n"
HAND_AFTER = "\n\nClosing remarks, no newline at the end"


def _doc(a: str = "old A", b: str = "old B") -> str:
    return (
        HAND_BEFORE
        + f"<!-- generated: a -->\n\n{a}\n\n<!-- /generated: a -->"
        + HAND_BETWEEN
        + f"<!-- generated: b -->\n{b}\n<!-- /generated: b -->"
        + HAND_AFTER
    )


# --------------------------------------------------------------------------------------------
# splice


def test_splice_replaces_only_the_block():
    text = _doc()
    out = record.splice(text, "a", "| new | table |\n|---|---|\n| 1 | 2 |\n")
    assert out == (
        HAND_BEFORE
        + "<!-- generated: a -->\n\n| new | table |\n|---|---|\n| 1 | 2 |\n\n<!-- /generated: a -->"
        + HAND_BETWEEN
        + "<!-- generated: b -->\nold B\n<!-- /generated: b -->"
        + HAND_AFTER
    )
    assert record.splice(out, "a", "| new | table |\n|---|---|\n| 1 | 2 |") == out  # idempotent


def test_splice_keeps_everything_outside_the_markers_byte_for_byte():
    text = _doc()
    span = record.blocks(text)["b"]
    out = record.splice(text, "b", "new B, with **Markdown**")
    new_span = record.blocks(out)["b"]
    assert out[: new_span.open_end] == text[: span.open_end]
    assert out[new_span.close_start :] == text[span.close_start :]
    assert out[new_span.open_end : new_span.close_start] == "\n\nnew B, with **Markdown**\n\n"
    assert out.encode() != text.encode() and out.endswith(HAND_AFTER)


def test_a_missing_block_is_appended_as_a_new_section():
    text = _doc()
    out = record.splice(text, "c", "| c |\n|---|", heading="Something new")
    assert out.startswith(text)  # nothing before it moved
    added = out[len(text) :]
    assert added.startswith("\n\n## Something new\n")  # the text had no final newline
    assert "<!-- generated: c -->\n\n| c |\n|---|\n\n<!-- /generated: c -->\n" in added
    assert list(record.blocks(out)) == ["a", "b", "c"]
    default = record.splice("# Results\n", "c", "x")
    assert default.startswith("# Results\n\n## Recorded: c\n") and "found no markers" in default
    assert record.splice(default, "c", "y").count("## Recorded: c") == 1  # replaced, not again


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            "<!-- generated: a -->\n<!-- generated: b -->\n<!-- /generated: b -->\n"
            "<!-- /generated: a -->\n",
            "line 2: block 'b' opens inside block 'a'",
        ),
        ("x\n<!-- generated: a -->\nbody\n", "line 2: block 'a' is never closed"),
        ("body\n<!-- /generated: a -->\n", "line 2: .* closes no open block"),
        (
            "<!-- generated: a -->\n<!-- /generated: b -->\n",
            "line 2: .*/generated: b.* inside block 'a'",
        ),
        (
            "<!-- generated: a -->\n<!-- /generated: a -->\n"
            "<!-- generated: a -->\n<!-- /generated: a -->\n",
            "line 3: a second block named 'a'",
        ),
        ("<!-- generated: a -->\n<!--generated: a-->\n", "line 2: malformed marker"),
        ("  <!-- generated: a -->\n<!-- /generated: a -->\n", "line 1: malformed marker"),
    ],
    ids=["nested", "never closed", "close without open", "crossed", "twice", "malformed", "indent"],
)
def test_unbalanced_or_nested_markers_are_refused(text, message):
    with pytest.raises(record.MarkerError, match=message):
        record.blocks(text)
    with pytest.raises(record.MarkerError, match=message):
        record.splice(text, "a", "new")


def test_new_content_may_hold_no_marker_and_names_are_checked():
    with pytest.raises(record.MarkerError, match="holds a marker line"):
        record.splice(_doc(), "a", "x\n<!-- /generated: a -->\ny")
    with pytest.raises(ValueError, match="block names"):
        record.splice(_doc(), "a b", "x")


# --------------------------------------------------------------------------------------------
# record_section


def _snapshot(dirty: bool = False):
    return record.Snapshot(commit="abc1234", dirty=dirty, started=0.0, load=0.5)


def _files(tmp_path: Path) -> tuple[Path, Path]:
    results = tmp_path / "RESULTS.md"
    results.write_bytes(_doc().encode())
    return results, tmp_path / "results"


def test_record_section_writes_the_block_with_its_provenance(tmp_path, capsys):
    results, out = _files(tmp_path)
    section = record.record_section(
        "a",
        "| x | y |\n|---|---|\n| 1 | 2 |",
        ".venv/bin/python benchmarks/a.py --trials 3",
        snapshot=_snapshot(dirty=True),
        results_md=results,
        results_dir=out,
    )
    text = results.read_text()
    inside = text[record.blocks(text)["a"].open_end : record.blocks(text)["a"].close_start]
    assert inside.startswith(
        "\n\n**Command** `.venv/bin/python benchmarks/a.py --trials 3`, **commit** `abc1234`"
        " (+ uncommitted changes)\n\nRecorded "
    )
    assert re.search(
        r"Recorded \d{4}-\d\d-\d\d \d\d:\d\d [+-]\d{4} by `benchmarks/record.py`", inside
    )
    assert f"{record.os.cpu_count()} CPUs" in inside and "Python " in inside
    assert "load 0.50 at the start" in inside
    from importlib.metadata import version

    assert f"Libraries: mujoco {version('mujoco')}, torch {version('torch')}" in inside
    assert inside.endswith("\n| x | y |\n|---|---|\n| 1 | 2 |\n\n")
    assert text.startswith(HAND_BEFORE) and HAND_BETWEEN in text and text.endswith(HAND_AFTER)
    assert "<!-- generated: b -->\nold B\n<!-- /generated: b -->" in text
    assert section == out / "sections" / "a.md"
    assert section.read_text().strip() == inside.strip()
    assert "block 'a' rewritten in" in capsys.readouterr().out

    clean = record.render_block("body", "cmd", _snapshot(dirty=False))
    assert clean.startswith("**Command** `cmd`, **commit** `abc1234`\n")


def test_record_section_appends_a_block_without_markers(tmp_path, capsys):
    results, out = _files(tmp_path)
    record.record_section(
        "new_one", "| t |\n|---|", "cmd", snapshot=_snapshot(), results_md=results, results_dir=out
    )
    text = results.read_text()
    assert text.startswith(_doc()) and list(record.blocks(text)) == ["a", "b", "new_one"]
    assert "\n## Recorded: new_one\n" in text
    assert "appended to" in capsys.readouterr().out


def test_a_failed_write_leaves_results_md_intact(tmp_path, monkeypatch):
    results, out = _files(tmp_path)
    before = results.read_bytes()
    real_replace, real_fsync = record.os.replace, record.os.fsync
    calls = {"fsync": 0}

    def replace(src, dst):  # the rename onto RESULTS.md fails
        if Path(dst) == results:
            raise OSError("rename failed")
        real_replace(src, dst)

    def fsync(fd):  # the second write (RESULTS.md's, after the section file's) fails half-way
        calls["fsync"] += 1
        if calls["fsync"] == 2:
            raise OSError("disk full")
        real_fsync(fd)

    for name, patched, message in (("replace", replace, "rename"), ("fsync", fsync, "disk full")):
        with monkeypatch.context() as patch:
            patch.setattr(record.os, name, patched)
            with pytest.raises(OSError, match=message):
                record.record_section(
                    "a", "new", "cmd", snapshot=_snapshot(), results_md=results, results_dir=out
                )
        assert results.read_bytes() == before
        assert sorted(p.name for p in tmp_path.iterdir()) == ["RESULTS.md", "results"]  # no temp
        assert (out / "sections" / "a.md").read_text().endswith("new\n")  # the block is kept
    assert calls["fsync"] == 2


def test_broken_markers_leave_results_md_unchanged_and_keep_the_block(tmp_path):
    results, out = _files(tmp_path)
    broken = _doc().replace("<!-- /generated: b -->", "")
    results.write_text(broken)
    with pytest.raises(record.MarkerError, match=r"never closed.*unchanged.*sections/a\.md"):
        record.record_section(
            "a", "new", "cmd", snapshot=_snapshot(), results_md=results, results_dir=out
        )
    assert results.read_text() == broken
    assert (out / "sections" / "a.md").read_text().endswith("new\n")


def test_write_atomic_keeps_the_mode(tmp_path):
    path = tmp_path / "f.md"
    path.write_text("old")
    path.chmod(0o640)
    record.write_atomic(path, "new")
    assert path.read_text() == "new" and path.stat().st_mode & 0o777 == 0o640


# --------------------------------------------------------------------------------------------
# Provenance


def test_uncommitted_changes_count_only_code_under_src_and_benchmarks():
    porcelain = "\n".join(
        [
            " M src/grasptune/cli.py",
            " M benchmarks/RESULTS.md",
            " M benchmarks/README.md",
            " M tests/test_cli.py",
            " M README.md",
            "?? src/grasptune/new.py",
            "R  benchmarks/old.py -> benchmarks/new.py",
            "M  benchmarks/plan.py",
        ]
    )
    assert record.changed_code(porcelain) == [
        "src/grasptune/cli.py",
        "benchmarks/old.py",
        "benchmarks/new.py",
        "benchmarks/plan.py",
    ]
    assert record.changed_code(" M benchmarks/RESULTS.md\n M docs/run.md\n") == []


def test_command_line_and_snapshot():
    line = record.command_line(BENCHMARKS / "plan.py", ["--objects", "a b", "--trials", "6"])
    argv = shlex.split(line)
    assert argv[1:] == ["benchmarks/plan.py", "--objects", "a b", "--trials", "6"]
    if Path(sys.executable).absolute().is_relative_to(REPO):
        assert not Path(argv[0]).is_absolute()  # .venv/bin/python, as the Makefile runs it
    assert shlex.split(record.command_line(BENCHMARKS / ".." / "benchmarks" / "run.py", []))[
        1:
    ] == ["benchmarks/run.py"]
    taken = record.Snapshot.take()
    assert taken.commit and isinstance(taken.dirty, bool) and taken.started > 0


# --------------------------------------------------------------------------------------------
# Every benchmark of `make bench` records its block, and RESULTS.md holds the markers


def _bench_scripts() -> list[str]:
    """The benchmark scripts the Makefile's ``bench`` recipe runs, in order."""
    makefile = (REPO / "Makefile").read_text()
    recipe = re.search(r"^bench:.*\n((?:\t.*\n?)+)", makefile, re.M)
    assert recipe, "the Makefile has no bench target"
    return re.findall(r"benchmarks/(\w+)\.py", recipe.group(1))


def _calls(tree: ast.AST) -> set[str]:
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            func = node.func
            names.add(func.id if isinstance(func, ast.Name) else getattr(func, "attr", ""))
    return names


def _strings(tree: ast.AST) -> set[str]:
    return {
        n.value for n in ast.walk(tree) if isinstance(n, ast.Constant) and isinstance(n.value, str)
    }


def test_every_bench_script_records_its_block():
    scripts = _bench_scripts()
    assert {"generation", "simulation", "finetune", "run"} <= set(scripts), scripts
    unknown = set(scripts) - set(BLOCKS)
    assert not unknown, f"add the RESULTS.md block(s) of {sorted(unknown)} to BLOCKS"
    for script in {*scripts, "reconstruction", "batch"}:
        tree = ast.parse((BENCHMARKS / f"{script}.py").read_text())
        calls = _calls(tree)
        assert "record_section" in calls, f"benchmarks/{script}.py never calls record_section"
        assert "add_record_options" in calls, f"benchmarks/{script}.py has no --no-record"
        missing = set(BLOCKS[script]) - _strings(tree)
        assert not missing, f"benchmarks/{script}.py does not name block(s) {sorted(missing)}"


def test_results_md_holds_a_balanced_marker_pair_per_block():
    text = RESULTS.read_text()
    found = record.blocks(text)  # raises on any unbalanced, nested or repeated marker
    for script in {*_bench_scripts(), "reconstruction"}:
        for name in BLOCKS[script]:
            assert name in found, f"RESULTS.md has no <!-- generated: {name} --> block"
            span = found[name]
            assert text.count(record.open_marker(name)) == 1
            assert text.count(record.close_marker(name)) == 1
            assert span.open_end < span.close_start
            assert "**Command**" in text[span.open_end : span.close_start] or name == "learning"
