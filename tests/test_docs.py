"""The README is a user's guide that stays true: its example runs, its links resolve, its
commands exist, and it stays short."""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from grasptune.cli import main

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
RESULTS = REPO / "benchmarks" / "RESULTS.md"

#: The README's size limit (issue 17: "at most about 15 KB").
MAX_README_BYTES = 15_000


def _section(text: str, title: str) -> str:
    """The body of the README's ``## title`` section."""
    match = re.search(rf"^## {re.escape(title)}\n(.*?)(?=^## |\Z)", text, re.M | re.S)
    assert match, f"README has no section '## {title}'"
    return match.group(1)


def _code_blocks(text: str, language: str = "") -> list[str]:
    return re.findall(rf"^```{language}\n(.*?)^```", text, re.M | re.S)


def _slug(heading: str) -> str:
    """GitHub's anchor of a Markdown heading."""
    slug = heading.strip().lower()
    slug = re.sub(r"[^\w\- ]", "", slug)
    return slug.replace(" ", "-")


def _anchors(markdown: str) -> set[str]:
    return {_slug(h) for h in re.findall(r"^#+ (.+)$", markdown, re.M)}


def test_readme_is_short():
    size = len(README.read_bytes())
    assert size <= MAX_README_BYTES, f"README.md is {size:,} bytes; move detail to docs/"


def test_readme_python_example_runs(tmp_path, monkeypatch, capsys):
    (example,) = _code_blocks(_section(README.read_text(), "From Python"), "python")
    (tmp_path / "examples").symlink_to(REPO / "examples")
    monkeypatch.chdir(tmp_path)
    exec(compile(example, "README.md (From Python)", "exec"), {"__name__": "readme_example"})
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "300 (300, 4, 4) (300, 750, 3)", out
    assert len(out) > 1 and "[[" in out[1]  # the best grasp's 4 x 4 pose in the base frame


def _local_links(page: Path) -> list[str]:
    links = re.findall(r"\]\(([^)\s]+)\)", page.read_text())
    return [link for link in links if not re.match(r"[a-z]+:", link)]


def test_readme_links_to_results():
    assert any(link.startswith("benchmarks/RESULTS.md#") for link in _local_links(README))


@pytest.mark.parametrize(
    "page",
    [README, RESULTS, *sorted((REPO / "docs").glob("*.md"))],
    ids=lambda p: str(p.relative_to(REPO)),
)
def test_links_resolve(page):
    """Each relative link of the README, RESULTS.md and docs/ names an existing file and heading."""
    for link in _local_links(page):
        path, _, anchor = link.partition("#")
        target = (page.parent / path).resolve() if path else page
        assert target.exists(), f"{page.name} links to missing {path}"
        if anchor and target.suffix == ".md":
            assert anchor in _anchors(target.read_text()), f"{page.name}: no heading for {link}"


def test_every_verb_in_the_readme_exists(capsys):
    table = _section(README.read_text(), "Commands")
    verbs = re.findall(r"^\| `([a-z-]+)", table, re.M)
    assert {"generate", "simulate", "finetune", "evaluate", "run", "export"} <= set(verbs)
    for verb in verbs:
        assert main([verb, "--help"]) == 0, verb
        assert "Usage: grasptune" in capsys.readouterr().out


def _console_script() -> str:
    """The installed ``grasptune`` entry point beside this interpreter (what users run)."""
    found = Path(sys.executable).with_name("grasptune")
    if found.is_file():
        return str(found)
    on_path = shutil.which("grasptune")
    if on_path is None:
        pytest.skip("the grasptune console script is not installed")
    return on_path


def test_quick_start_commands_have_the_documented_options():
    blocks = _code_blocks(_section(README.read_text(), "Quick start"))
    commands = [
        line
        for block in blocks
        for line in block.splitlines()
        if line.startswith((".venv/bin/grasptune ", "grasptune "))
    ]
    assert commands, "the quick start shows no grasptune command"
    for line in commands:
        argv = shlex.split(line.split("#")[0])
        verb, options = argv[1], [a for a in argv[2:] if a.startswith("--")]
        result = subprocess.run(
            [_console_script(), verb, "--help"],
            capture_output=True,
            text=True,
            env={**os.environ, "COLUMNS": "200"},
        )
        assert result.returncode == 0, result.stderr
        for option in options:
            assert option in result.stdout, f"`grasptune {verb}` has no option {option}"
        assert (REPO / argv[2]).exists(), f"the quick start's input {argv[2]} is missing"


@pytest.mark.parametrize(
    ("module", "extra"),
    [("open3d", "reconstruct"), ("plotly.graph_objects", "report"), ("ray", "ray")],
)
def test_a_missing_extra_is_one_error_naming_it(module, extra, monkeypatch, capsys):
    """The README's promise: without an extra, the command fails with one line naming it."""
    from grasptune.cli import app
    from grasptune.errors import GrasptuneError
    from grasptune.extras import require

    for name in {module, module.split(".")[0]}:
        monkeypatch.setitem(sys.modules, name, None)  # as if not installed
    with pytest.raises(GrasptuneError, match=rf"pip install 'grasptune\[{extra}\]'$") as error:
        require(module, "this command")
    assert isinstance(error.value, ImportError)  # `except ImportError` fallbacks still apply

    @app.command("needs-extra", hidden=True)
    def _needs_extra() -> None:
        require(module, "this command")

    try:
        assert main(["needs-extra"]) == 2
    finally:
        app.registered_commands.pop()
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("grasptune: error: this command needs "), err
