# Build parameters of the default reachability map (build_reachability_map reads them;
# scripts/setup builds the map once per robot and parameter set and caches it).
reachability_map:
  # Edge of the map's cells, in the arm mount frame: radial distance from the first
  # joint's axis and height [m]. The paper uses 0.03; 0.02 with 40 samples is the
  # smallest setting of bench/reachability_accuracy.py's sweep with precision >= 99 %
  # and recall >= 95 % against IK, and fits in 64 MB.
  resolution_m: 0.02
  # Samples per sampled arm joint over its range (or one turn, if the range is wider).
  # The paper samples 20 per joint; the first joint is not sampled (the map is symmetric
  # about its axis) and neither is a last joint that moves neither the tool point nor
  # the approach axis.
  samples_per_joint: 40
  # Widest approach cone the map answers: angle between the tool's approach axis and
  # the disc's inward normal (-normal) [deg]. Queries may ask for narrower cones.
  approach_cone_deg: 20.0
  # Approach direction bins per cube face edge (6 * n^2 bins over the sphere).
  direction_bins_per_face: 12
  # Configurations kept per (cell, approach bin), best manipulability first: the
  # alternatives tried when the best one collides with the environment.
  configurations_per_bin: 3
  # Clearance the arm keeps from the rest of the robot [m]: closer counts as colliding.
  collision_margin_m: 0.01
