# One base placement (BP): where the mobile base parks and what the arm cleans from there.

# Pose of the base footprint in the planning frame: z = 0, rotation about z only (yaw).
geometry_msgs/Pose pose
# Lift joint position [m] to use at this placement (0 = lowest).
float64 lift_height
# Indices into PlacementPlan.discs cleaned from this placement, in tour order.
# Each covered disc is assigned to exactly one placement.
uint32[] disc_indices
# Sum over the assigned discs of the arm's manipulability sqrt(det(J J^T)) [-].
float64 manipulability
# Length of the open tour through the assigned disc centres [m] (the search's tour).
float64 tour_length
# Contact length of the coverage path (raster passes) over the assigned discs [m]: what the
# execution sweeps, and what its path coverage is measured against.
float64 path_length
# Time to sweep that coverage path at the arm's Cartesian speed, with its accelerations
# and lifted transfers between strips (core/coverage_path.py, the model the execution
# node's trajectories are checked against) [s].
float64 cleaning_time
