"""Object models from posed RGB-D captures: capture planning, synthetic captures, TSDF fusion.

Modules, one concept each: :mod:`camera` (pinhole intrinsics and poses), :mod:`plan` (where the
camera goes), :mod:`sensor` (the depth noise model), :mod:`render` (synthetic captures of a mesh),
:mod:`capture` (the capture folder format), :mod:`fusion` (posed depth to a watertight mesh),
:mod:`contour` (marching tetrahedra), :mod:`compare` (reconstruction against the truth) and
:mod:`commands` (the CLI verbs). Open3D is imported inside the functions that need it.
"""
