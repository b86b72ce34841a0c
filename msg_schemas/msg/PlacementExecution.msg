# What happened at one base placement of an execution (ExecuteBasePlacements result).

# Where the plan put the base, and where it was localised after driving there
# (base footprint in the planning frame: z = 0, rotation about z only).
geometry_msgs/Pose planned_pose
geometry_msgs/Pose reached_pose
# Lift joint position used here [m].
float64 lift_height
# Discs the plan assigned to this placement (indices into the plan's discs).
uint32[] planned_disc_indices
# Discs cleaned from here: the plan's own that stayed reachable from the reached pose, and
# discs moved here from earlier placements that lost them (re-partition).
uint32[] cleaned_disc_indices
# Coverage path over planned_disc_indices, as planned [m] (raster passes, contact only).
float64 planned_path_length
# Length of that path the tool actually swept from the reached pose [m].
float64 executed_path_length
# executed_path_length / planned_path_length [0..1] (1 when nothing was planned): the
# paper's path coverage, before discs lost here are moved to a later placement.
float64 path_coverage
# Cleaning time estimated by the planner's coverage-path model, and as executed (arm
# trajectory from first to last contact, in the node's clock: sim time in simulation) [s].
float64 planned_cleaning_time
float64 cleaning_time
# Local base corrections made here before the last discs were given up (0 = none).
uint32 correction_moves
