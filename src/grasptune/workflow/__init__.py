"""``grasptune run``: every stage for one object, in one resumable run folder."""
