"""Write a benchmark's tables into ``benchmarks/RESULTS.md``, with the command and commit.

``RESULTS.md`` holds one generated block per recorded benchmark, between two marker lines::

    <!-- generated: NAME -->
    ...
    <!-- /generated: NAME -->

:func:`record_section` replaces what lies between the two markers of ``NAME`` by a new block (the
command, the commit, the date, the machine, then the benchmark's Markdown tables) and leaves
every byte outside the markers, the hand-written commentary, as it was. A name without markers
is appended as a new section at the end, never dropped. The file is replaced atomically (a
temporary file beside it, then :func:`os.replace`), so it is never left half-written; the same
block is also written to ``benchmarks/results/sections/NAME.md`` first.

:func:`splice` is the pure part: text in, text out. Benchmarks use it like this::

    from record import add_record_options, command_line, record_section, snapshot

    add_record_options(parser, "simulation")  # --no-record, --record-as NAME
    started = snapshot()  # commit, changes and time, taken before the run
    ...
    if not args.no_record:
        record_section(args.record_as, markdown, command_line(__file__, argv), snapshot=started)
"""

from __future__ import annotations

import argparse
import contextlib
import os
import platform
import re
import shlex
import stat
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
RESULTS_MD = REPO_ROOT / "benchmarks" / "RESULTS.md"
RESULTS_DIR = REPO_ROOT / "benchmarks" / "results"
#: Tracked files whose uncommitted changes mark a record ``(+ uncommitted changes)``: the code
#: (``src/``, ``benchmarks/``), not the Markdown beside the benchmarks (RESULTS.md itself changes
#: with every record).
CODE_DIRS = ("src/", "benchmarks/")
NAME = re.compile(r"[A-Za-z0-9_.-]+")
MARKER = re.compile(r"^<!-- (/?)generated: ([A-Za-z0-9_.-]+) -->[ \t]*\r?$")
#: Anything that starts like a marker; a line matching this but not ``MARKER`` is an error.
MARKER_LIKE = re.compile(r"^\s*<!--\s*/?\s*generated\b", re.IGNORECASE)


class MarkerError(ValueError):
    """The markers of a generated block are missing their pair, nested, repeated or malformed."""


def open_marker(name: str) -> str:
    return f"<!-- generated: {name} -->"


def close_marker(name: str) -> str:
    return f"<!-- /generated: {name} -->"


@dataclass(frozen=True)
class Span:
    """Where one block's markers are: ``open_end`` is the end of the opening marker's text (before
    its line break), ``close_start`` the start of the closing marker's line."""

    name: str
    open_start: int
    open_end: int
    close_start: int
    close_end: int


def _marker_lines(text: str) -> Iterator[tuple[int, int, int, str]]:
    """(line number, start offset, end offset without the line break, line) of each line that
    looks like a marker."""
    offset = 0
    for number, line in enumerate(text.splitlines(keepends=True), start=1):
        bare = line.rstrip("\n")
        if MARKER_LIKE.match(bare):
            yield number, offset, offset + len(bare), bare
        offset += len(line)


def blocks(text: str) -> dict[str, Span]:
    """Every generated block of ``text`` by name, in order; :class:`MarkerError` when a marker is
    malformed, a block opens inside another, a marker has no pair, or a name appears twice."""
    found: dict[str, Span] = {}
    current: tuple[str, int, int, int] | None = None  # name, line, start, end of the opening
    for number, start, end, line in _marker_lines(text):
        match = MARKER.match(line)
        if match is None:
            raise MarkerError(f"line {number}: malformed marker {line.strip()!r}")
        closing, name = match.group(1) == "/", match.group(2)
        if not closing:
            if current is not None:
                raise MarkerError(
                    f"line {number}: block {name!r} opens inside block {current[0]!r} "
                    f"(opened on line {current[1]}); blocks cannot nest"
                )
            if name in found:
                raise MarkerError(f"line {number}: a second block named {name!r}")
            current = (name, number, start, start + len(open_marker(name)))
        elif current is None:
            raise MarkerError(f"line {number}: {close_marker(name)!r} closes no open block")
        elif current[0] != name:
            raise MarkerError(
                f"line {number}: {close_marker(name)!r} inside block {current[0]!r} "
                f"(opened on line {current[1]})"
            )
        else:
            found[name] = Span(name, current[2], current[3], start, end)
            current = None
    if current is not None:
        raise MarkerError(f"line {current[1]}: block {current[0]!r} is never closed")
    return found


def _check_name(name: str) -> None:
    if not NAME.fullmatch(name):
        raise ValueError(f"block names are letters, digits, '_', '.' and '-': {name!r}")


def splice(text: str, name: str, block: str, heading: str | None = None) -> str:
    """``text`` with the content of block ``name`` replaced by ``block``.

    Only the bytes between the end of the opening marker and the start of the closing marker
    change (the new content is ``block`` between blank lines). Without markers for ``name``, a
    new section (``## heading``, a note, the markers and ``block``) is appended at the end. The
    whole text's markers are checked first (:func:`blocks`), and ``block`` may hold none.
    """
    _check_name(name)
    if any(True for _ in _marker_lines(block)):
        raise MarkerError(f"the new content of block {name!r} holds a marker line")
    inner = "\n\n" + block.strip("\n") + "\n\n"
    span = blocks(text).get(name)
    if span is not None:
        return text[: span.open_end] + inner + text[span.close_start :]
    title = heading or f"Recorded: {name}"
    note = (
        f"*`benchmarks/record.py` found no markers for `{name}` above and appended this "
        "section: move it where it belongs and write its commentary.*"
    )
    lead = "" if not text else "\n" if text.endswith("\n") else "\n\n"
    return f"{text}{lead}## {title}\n\n{note}\n\n{open_marker(name)}{inner}{close_marker(name)}\n"


# --------------------------------------------------------------------------------------------
# Where a figure came from


def _git(*args: str) -> str | None:
    try:
        return subprocess.run(
            ["git", "-C", str(REPO_ROOT), *args], capture_output=True, text=True, check=True
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        return None


def changed_code(porcelain: str) -> list[str]:
    """The paths of ``git status --porcelain`` output that count as uncommitted code changes:
    tracked files under ``src/`` or ``benchmarks/``, Markdown files excepted."""
    paths = []
    for line in porcelain.splitlines():
        if len(line) < 4 or line.startswith(("??", "!!")):
            continue
        for path in line[3:].split(" -> "):
            path = path.strip().strip('"')
            if path.startswith(CODE_DIRS) and not path.endswith(".md"):
                paths.append(path)
    return paths


@dataclass(frozen=True)
class Snapshot:
    """The code a benchmark ran: its commit and whether it had uncommitted changes, taken when
    it started (others may commit while it runs), with the time and the load then."""

    commit: str
    dirty: bool
    started: float
    load: float | None

    @classmethod
    def take(cls) -> Snapshot:
        commit = (_git("rev-parse", "--short", "HEAD") or "").strip() or "unknown"
        porcelain = _git("status", "--porcelain", "--untracked-files=no")
        try:
            load: float | None = os.getloadavg()[0]
        except OSError:
            load = None
        return cls(commit, bool(changed_code(porcelain or "")), time.time(), load)


def snapshot() -> Snapshot:
    """:meth:`Snapshot.take`: call it when the benchmark starts."""
    return Snapshot.take()


def machine() -> str:
    """CPU count, processor (or machine) and Python version of this machine."""
    return (
        f"{os.cpu_count()} CPUs, {platform.processor() or platform.machine()}, "
        f"Python {platform.python_version()}"
    )


LIBRARIES = ("mujoco", "torch", "trimesh", "numpy", "coacd", "numba")
"""The libraries whose versions a block records: a new MuJoCo or torch can move a figure with
the code unchanged."""


def library_versions(names: tuple[str, ...] = LIBRARIES) -> str:
    """``name version`` of each installed library of ``names``, comma-separated (missing ones
    left out)."""
    from importlib.metadata import PackageNotFoundError, version

    found = []
    for name in names:
        try:
            found.append(f"{name} {version(name)}")
        except PackageNotFoundError:
            continue
    return ", ".join(found)


def _duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.1f} min"
    return f"{seconds / 3600:.1f} h"


def command_line(script: str | Path, argv: list[str] | None = None) -> str:
    """The shell command that ran ``script`` with ``argv`` (default ``sys.argv[1:]``), with the
    interpreter and the script relative to the repository where they lie in it."""

    def shown(path: str | Path) -> str:
        full = Path(os.path.abspath(path))  # absolute, with ".." resolved but links kept
        return str(full.relative_to(REPO_ROOT)) if full.is_relative_to(REPO_ROOT) else str(full)

    argv = sys.argv[1:] if argv is None else list(argv)
    return shlex.join([shown(sys.executable), shown(script), *argv])


def render_block(
    body: str, command: str, source: Snapshot, finished: float | None = None, host: str = ""
) -> str:
    """The block's content: command and commit, date and machine, then ``body``."""
    finished = time.time() if finished is None else finished
    changes = " (+ uncommitted changes)" if source.dirty else ""
    when = time.strftime("%Y-%m-%d %H:%M %z", time.localtime(finished))
    load = "" if source.load is None else f", load {source.load:.2f} at the start"
    libraries = library_versions()
    libraries = f" Libraries: {libraries}." if libraries else ""
    return (
        f"**Command** `{command}`, **commit** `{source.commit}`{changes}\n\n"
        f"Recorded {when} by `benchmarks/record.py`, after "
        f"{_duration(max(0.0, finished - source.started))} on {host or machine()}{load}."
        f"{libraries}\n\n" + body.strip("\n") + "\n"
    )


# --------------------------------------------------------------------------------------------
# Writing


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file beside it and :func:`os.replace`: the
    file is the old one or the new one, never a part; the old mode is kept."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(text.encode("utf-8"))
            handle.flush()
            os.fsync(handle.fileno())
        mode = stat.S_IMODE(path.stat().st_mode) if path.exists() else 0o644
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


@contextlib.contextmanager
def _locked(lock: Path) -> Iterator[None]:
    """Hold an exclusive lock on ``lock``, so two benchmarks recording at once do not lose one
    another's block."""
    import fcntl

    lock.parent.mkdir(parents=True, exist_ok=True)
    with open(lock, "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def record_section(
    name: str,
    body_markdown: str,
    command: str,
    *,
    snapshot: Snapshot | None = None,
    results_md: Path = RESULTS_MD,
    results_dir: Path = RESULTS_DIR,
    heading: str | None = None,
) -> Path:
    """Write block ``name`` (command, commit, date, machine, then ``body_markdown``) to
    ``results_dir/sections/NAME.md`` and into ``results_md`` between its markers (appended as a
    new section where they are missing), leaving the rest of ``results_md`` as it was.

    ``snapshot`` is the code the benchmark ran (default: taken now). :class:`MarkerError` leaves
    ``results_md`` unchanged; the block is still in the section file. Returns that file.
    """
    _check_name(name)
    block = render_block(body_markdown, command, snapshot or Snapshot.take())
    if any(True for _ in _marker_lines(block)):
        raise MarkerError(f"the new content of block {name!r} holds a marker line")
    section = results_dir / "sections" / f"{name}.md"
    section.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(section, block)
    if not results_md.is_file():
        raise FileNotFoundError(f"{results_md} is missing; the block is in {section}")
    with _locked(results_dir / ".record.lock"):
        text = results_md.read_bytes().decode("utf-8")  # bytes: keep every line break as is
        try:
            new = splice(text, name, block, heading)
        except MarkerError as error:
            raise MarkerError(
                f"{results_md}: {error}; the file is unchanged, the block is in {section}"
            ) from error
        if new != text:
            write_atomic(results_md, new)
    where = "appended to" if name not in blocks(text) else "rewritten in"
    print(f"recorded: block {name!r} {where} {results_md} (also {section})", flush=True)
    return section


def add_record_options(
    parser: argparse.ArgumentParser, name: str | None, default_text: str | None = None
) -> None:
    """``--no-record`` and ``--record-as NAME`` (default ``name``, described in the help as
    ``default_text`` when given) on a benchmark's parser."""
    parser.add_argument(
        "--no-record",
        action="store_true",
        help="do not write the tables into benchmarks/RESULTS.md (a quick trial run)",
    )
    parser.add_argument(
        "--record-as",
        metavar="NAME",
        default=name,
        help=f"the RESULTS.md block to rewrite (default: {default_text or name}); a name "
        "without markers there is appended as a new section",
    )
