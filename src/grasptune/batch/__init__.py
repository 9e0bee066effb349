"""Datasets for many objects: the batch's objects, one task per object, the driver's manifest."""
