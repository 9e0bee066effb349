"""The online grasping path: a depth view or a point cloud, its grasp candidates, a scorer,
and the ranked grasps."""
