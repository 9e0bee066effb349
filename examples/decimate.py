"""Make a bundled example mesh from a YCB scan: closed, decimated, with its licence.

    .venv/bin/python examples/decimate.py ../shared/objects/048_hammer.obj examples/048_hammer.obj \
        --close 0.0006

The scan is reduced to about ``--faces`` triangles by quadric decimation (trimesh's
``simplify_quadric_decimation``, the ``fast_simplification`` package), its largest connected
piece kept, and written as a plain OBJ in metres, in the scanner's frame, with the YCB licence
and credit in its header.

Some scans are open along seams (the YCB hammer has a crack of T-junctions around its whole
outline, and a separate cap over a hole). With ``--close PITCH`` the surface is first remeshed
watertight: its signed distance is sampled on a grid of ``PITCH`` metres (the distance to dense
surface samples, the sign from which side of the sampled shell a node lies on, found by filling
the shell's interior) and its zero level extracted by marching cubes (scikit-image, needed only
for this: ``pip install scikit-image``). The new surface stays within about PITCH of the scan;
the script prints how far. Without ``--close`` holes stay as the scan has them and the header
counts their edges.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import trimesh
from scipy import ndimage
from scipy.spatial import cKDTree

CREDIT = """\
# {name}, decimated: YCB Object and Model Set, Google-16k scan (textured.obj)
# Copyright 2015 YCB Authors. Licensed under CC BY 4.0 (https://creativecommons.org/licenses/by/4.0/).
# Credit: B. Calli, A. Walsman, A. Singh, S. Srinivasa, P. Abbeel, A. M. Dollar, "Benchmarking in
# Manipulation Research: The YCB Object and Model Set and Benchmarking Protocols", IEEE RAM 2015.
# Changes: vertices merged, stray slivers dropped, decimated from {before:,} to {after:,} triangles
# (quadric decimation, examples/decimate.py), textures and materials removed. Units: metres, the
# scanner's frame.
"""


def close_by_remeshing(mesh: trimesh.Trimesh, pitch: float) -> trimesh.Trimesh:
    """A watertight surface within about ``pitch`` (metres) of ``mesh``, from the zero level of
    its signed distance on a grid of that pitch (see the module docstring)."""
    try:
        from skimage.measure import marching_cubes
    except ImportError as exc:
        raise SystemExit("--close needs scikit-image: pip install scikit-image") from exc
    count = int(mesh.area / (0.25 * pitch) ** 2)  # samples 4 per pitch apart
    samples, _ = trimesh.sample.sample_surface(mesh, count, seed=0)
    low = mesh.bounds[0] - 5 * pitch
    shape = np.ceil((mesh.bounds[1] + 5 * pitch - low) / pitch).astype(int) + 1
    shell = np.zeros(shape, dtype=bool)
    shell[tuple(np.floor((samples - low) / pitch + 0.5).astype(int).T)] = True
    shell = ndimage.binary_dilation(shell)
    inside = ndimage.binary_fill_holes(shell) & ~shell
    if not inside.any():
        raise SystemExit(
            f"the sampled shell is not closed at a pitch of {pitch} m: try a larger one"
        )
    # A shell node is on the side of the nearest node off the shell.
    _, nearest = ndimage.distance_transform_edt(shell, return_indices=True)
    nodes = np.argwhere(shell)
    distance, _ = cKDTree(samples).query(low + nodes * pitch, workers=-1)
    on_inside = inside[tuple(nearest[(slice(None), *nodes.T)])]
    field = np.where(inside, -2 * pitch, 2 * pitch).astype(np.float32)
    field[tuple(nodes.T)] = np.where(on_inside, -distance, distance)
    vertices, faces, _, _ = marching_cubes(field, level=0.0, spacing=(pitch,) * 3)
    closed = trimesh.Trimesh(vertices + low, faces, process=True)
    closed = max(closed.split(only_watertight=False), key=lambda piece: len(piece.faces))
    if closed.volume < 0:
        closed.invert()
    return closed


def decimate(mesh: trimesh.Trimesh, faces: int, close: float | None = None) -> trimesh.Trimesh:
    """``mesh`` (closed by :func:`close_by_remeshing` at pitch ``close``, metres, if given),
    decimated to about ``faces`` triangles, its largest piece."""
    if close:
        mesh = close_by_remeshing(mesh, close)
    small = mesh.simplify_quadric_decimation(face_count=faces)
    small.merge_vertices()
    return max(small.split(only_watertight=False), key=lambda piece: len(piece.faces))


def deviation_mm(a: trimesh.Trimesh, b: trimesh.Trimesh) -> tuple[float, float]:
    """95th percentile and largest distance, millimetres, from samples of ``a`` to ``b``'s."""
    distance, _ = cKDTree(b.sample(200_000, seed=1)).query(a.sample(200_000, seed=2))
    return float(np.percentile(distance, 95) * 1e3), float(distance.max() * 1e3)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("source", type=Path, help="the scan, an OBJ in metres")
    parser.add_argument("out", type=Path, help="the OBJ to write")
    parser.add_argument("--faces", type=int, default=4000, help="triangles to keep (about)")
    parser.add_argument("--close", type=float, metavar="PITCH", help="remesh watertight first")
    args = parser.parse_args(argv)
    scan = trimesh.load(args.source, force="mesh", process=True)
    mesh = decimate(scan, args.faces, args.close)
    body = trimesh.exchange.obj.export_obj(mesh, include_normals=False, include_texture=False)
    body = "\n".join(line for line in body.splitlines() if not line.startswith("#"))
    name = args.source.stem
    header = CREDIT.format(name=name, before=len(scan.faces), after=len(mesh.faces))
    if args.close:
        header += (
            f"# Closed first: remeshed from its signed distance on a {args.close * 1e3:g} mm grid "
            "(marching cubes).\n"
        )
    if not mesh.is_watertight:
        edges = len(trimesh.grouping.group_rows(mesh.edges_sorted, require_count=1))
        header += f"# Not closed: {edges} open edges along the scan's seams, as in the scan.\n"
    args.out.write_text(header + body + "\n")
    p95, largest = deviation_mm(scan, mesh)
    print(
        f"{args.out}: {len(mesh.faces):,} faces (from {len(scan.faces):,}), watertight "
        f"{mesh.is_watertight}, volume {mesh.volume * 1e6:.1f} cm³ (scan {scan.volume * 1e6:.1f}); "
        f"scan to it: 95 % within {p95:.2f} mm, at most {largest:.2f} mm"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
