"""The crowd world: geometry, pedestrians, robot, lidar, maps. Knows nothing of RL or planners."""
