"""The run report: one self-contained HTML page of a ``grasptune run`` folder.

```
report/
  data.py      read a run folder (summary.json, dataset, baseline) into plain arrays and dicts
  figures.py   matplotlib figures (score distributions, funnel, timings), inlined as SVG
  view3d.py    the interactive 3D view (plotly): the object and its grasps, with filters
  html.py      the page, written atomically
  commands.py  the ``grasptune report`` verb
```

Visual libraries (matplotlib, plotly) are imported by these modules only, and only when a report
is made: importing this package (as the CLI does to register the verb) imports neither.
"""

from __future__ import annotations

from pathlib import Path

from grasptune import defaults

DEFAULT_MAX_GRASPS = defaults.REPORT_MAX_GRASPS
"""Grasps drawn in the 3D view unless told otherwise (keeps the page near 5 MB)."""


def write_report(
    run_dir: str | Path, out: str | Path | None = None, max_grasps: int = DEFAULT_MAX_GRASPS
) -> Path:
    """Render the report of the run folder ``run_dir`` to ``out`` (default ``report.html`` in it).

    Optional parts that are missing (no baseline, no simulation, no evaluation yet) are reported
    as missing on the page. Raises :class:`~grasptune.errors.GrasptuneError` for a folder that is
    not a run folder (no or broken ``summary.json``) or an unreadable dataset. Returns ``out``.
    """
    from grasptune.report.html import write_report as _write

    return _write(run_dir, out, max_grasps)
