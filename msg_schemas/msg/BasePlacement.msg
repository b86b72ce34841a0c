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
# Length of the open tour through the assigned disc centres [m].
float64 tour_length
# tour_length / arm Cartesian speed [s].
float64 cleaning_time
