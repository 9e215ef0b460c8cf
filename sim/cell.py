"""The guidance cell's layout, as scene.xml draws it: where the known-goal task starts and ends, and the
keep-out zone around the robot's column (thesis sec. 4.3: the straight line to the goal runs through the
robot's structure, so the operator must take a curved path)."""

P_START_WORLD_M = (0.10, -0.50, 0.45)  # grip at the start [m], handle pointing down
P_GOAL_XY_M = (0.10, 0.50)  # the goal is the vertical line through this point [m]
KEEPOUT_CENTER_XY_M = (0.0, 0.0)  # the robot's column
KEEPOUT_RADIUS_M = 0.25
