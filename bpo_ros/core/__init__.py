"""
The ROS-free planning core of bpo_ros: one module per step of the method.

- :mod:`robot`: the robot description (URDF + robot.yaml) in pinocchio and coal.
- :mod:`kinematics`: batched forward kinematics, Jacobian and manipulability.
- :mod:`reachability`: the offline reachability map and its query;
  :mod:`reachability_build` builds it, :mod:`reachability_format` is its file, options
  and default path, :mod:`collision_split` the robot's collision pairs split between the
  build and queries, :mod:`environment` the fixture's occupancy the arm keeps out of.
- :mod:`inverse_kinematics`: IK for a tool on a disc (position + approach cone).
- :mod:`surface`: Scale-Like Discs from a point cloud (``fit_slds``).
- :mod:`placements`: candidate and favoured base placements.
- :mod:`objectives`: coverage, time and manipulability of sets; the partition.
- :mod:`tour`: open tours through disc centres.
- :mod:`optimization`: NSGA-II over sets of favoured placements.
- :mod:`refinement`: local fine-tuning of the chosen placements and lift heights.
- :mod:`verification`: IK check of a plan's claims.
- :mod:`coverage_path`: raster passes over a placement's discs, and their cleaning time.
- :mod:`trajectory`: IK of the coverage waypoints and the arm's joint trajectory (timed by
  :mod:`topp_ra`).
- :mod:`pipeline`: the whole plan (``plan``).
- :mod:`base_control`: the base's pose controller (turn, straight drive, turn).
- :mod:`simulation`: the simulated robot's physics: base, joint controllers, localisation.
- :mod:`config`: the one parameter table; :mod:`scenes`: synthetic fixtures.

Transform convention, everywhere: ``a_T_b`` is the 4x4 pose of frame b expressed in
frame a (pinocchio's ``aMb``); ``world_T_base`` is a base placement. Lengths are in
metres, angles in radians, times in seconds.
"""
