"""``python -m grasptune``: the same as the ``grasptune`` command."""

from grasptune.launch import main

main()
