"""Export grasptune datasets to other projects' grasp formats (GraspNet, ACRONYM, PointNetGPD).

* :mod:`~grasptune.export.formats`: pure array conversions, both ways, with the layout facts and
  their sources;
* :mod:`~grasptune.export.files`: atomic writers and the matching readers;
* :mod:`~grasptune.export.exporter`: the stage, dataset file → format file;
* :mod:`~grasptune.export.commands`: the ``grasptune export`` verb.
"""
