"""Learning: grasp networks, their training and online use on scene point clouds."""
