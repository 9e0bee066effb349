"""The camera, its depth-noise model and the renderer, shared by reconstruction, the evaluation
and the training's table views."""
