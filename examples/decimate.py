"""Make a bundled example mesh from a YCB scan: merged vertices, stray slivers dropped, decimated.

    .venv/bin/python examples/decimate.py ../shared/objects/048_hammer.obj examples/048_hammer.obj

The scan's largest connected piece is kept (the Google-16k scans carry a few two-face slivers
beside the object), reduced to about ``--faces`` triangles by quadric decimation (trimesh's
``simplify_quadric_decimation``, the ``fast_simplification`` package) and written as a plain
OBJ in metres, in the scanner's frame, with the YCB licence and credit in its header. Holes
are left as the scan has them (the header counts their edges; ``grasptune`` notes them on load).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import trimesh

CREDIT = """\
# {name}, decimated: YCB Object and Model Set, Google-16k scan (textured.obj)
# Copyright 2015 YCB Authors. Licensed under CC BY 4.0 (https://creativecommons.org/licenses/by/4.0/).
# Credit: B. Calli, A. Walsman, A. Singh, S. Srinivasa, P. Abbeel, A. M. Dollar, "Benchmarking in
# Manipulation Research: The YCB Object and Model Set and Benchmarking Protocols", IEEE RAM 2015.
# Changes: vertices merged, stray slivers dropped, decimated from {before:,} to {after:,} triangles
# (quadric decimation, examples/decimate.py), textures and materials removed. Units: metres, the
# scanner's frame.
"""


def decimate(source: Path, faces: int) -> tuple[trimesh.Trimesh, int]:
    """The largest piece of the mesh at ``source``, decimated to about ``faces`` triangles, and
    the face count it had before."""
    mesh = trimesh.load(source, force="mesh", process=True)
    before = len(mesh.faces)
    pieces = mesh.split(only_watertight=False)
    largest = max(pieces, key=lambda piece: len(piece.faces))
    small = largest.simplify_quadric_decimation(face_count=faces)
    small.merge_vertices()
    return small, before


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("source", type=Path, help="the scan, an OBJ in metres")
    parser.add_argument("out", type=Path, help="the OBJ to write")
    parser.add_argument("--faces", type=int, default=4000, help="triangles to keep (about)")
    args = parser.parse_args(argv)
    mesh, before = decimate(args.source, args.faces)
    body = trimesh.exchange.obj.export_obj(mesh, include_normals=False, include_texture=False)
    body = "\n".join(line for line in body.splitlines() if not line.startswith("#"))
    name = args.source.stem
    header = CREDIT.format(name=name, before=before, after=len(mesh.faces))
    if not mesh.is_watertight:
        edges = len(trimesh.grouping.group_rows(mesh.edges_sorted, require_count=1))
        header += f"# Not closed: {edges} open edges along the scan's seams, as in the scan.\n"
    args.out.write_text(header + body + "\n")
    print(
        f"{args.out}: {len(mesh.faces):,} faces (from {before:,}), watertight {mesh.is_watertight}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
