"""CLI verb of the report stage: ``grasptune report RUN_DIR``.

:func:`register` adds it to the ``grasptune`` Typer app. Errors are
:class:`~grasptune.errors.GrasptuneError` (one line, exit status 2, printed by ``cli.main``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from grasptune.report import DEFAULT_MAX_GRASPS


def register(app: typer.Typer) -> None:
    """Add the ``report`` verb to ``app``."""

    @app.command()
    def report(
        run_dir: Annotated[Path, typer.Argument(help="Run folder of grasptune run.")],
        out: Annotated[
            Path | None,
            typer.Option("--out", "-o", help="HTML file to write (default RUN_DIR/report.html)."),
        ] = None,
        max_grasps: Annotated[
            int, typer.Option(help="Grasps drawn in the 3D view (evenly in score order).")
        ] = DEFAULT_MAX_GRASPS,
    ) -> None:
        """Render a run folder's report: one self-contained HTML page that works offline."""
        from grasptune.console import stderr_console
        from grasptune.report.html import file_size_mb, write_report

        path = write_report(run_dir, out, max_grasps)
        stderr_console().print(f"wrote {path} ({file_size_mb(path):.1f} MB)")
