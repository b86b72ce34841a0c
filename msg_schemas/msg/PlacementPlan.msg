# A set of base placements that together cover a surface, in visiting order.

# frame_id: the planning frame of every pose, point and vector below; stamp: when planned.
std_msgs/Header header
# Placements in the order the robot visits them. Empty = no plan.
BasePlacement[] placements
# The surface discs the plan was made for; placements refer to them by index.
# Empty in Pareto-front members: they index the discs of the response's chosen plan.
SurfaceDisc[] discs
# Share of the surface (disc area) reachable according to the reachability map [0..1].
float64 coverage
# Share of the surface whose assigned pose was confirmed by inverse kinematics [0..1];
# -1 = not verified (Pareto-front members).
float64 verified_coverage
# Share of the surface that stays reachable when each base is off its pose by the expected
# localisation error (the planner's robustness parameters) [0..1]; -1 = not computed.
float64 robust_coverage
# Total time: cleaning time of all placements + driving between them [s].
float64 time
# Driving part of time, at the base speed, in visiting order [s].
float64 driving_time
# Sum of manipulability over all covered discs [-].
float64 manipulability
# Discs no placement covers (indices into discs).
uint32[] uncovered_disc_indices
# Discs the map claims but inverse kinematics could not confirm (indices into discs).
uint32[] unverified_disc_indices

# Provenance: with the same inputs, seed and parameters the planner returns the same plan.
uint32 seed
# SHA-256 of the reachability map file content and of the robot description (URDF + robot.yaml).
string reachability_map_hash
string robot_hash
# The planner parameters in force, as YAML.
string parameters_yaml
