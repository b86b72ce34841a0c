"""
The ROS-free planning core of bpo_ros: one module per step of the method.

- :mod:`robot`: the robot description (URDF + robot.yaml) in pinocchio and coal.
- :mod:`kinematics`: batched forward kinematics and manipulability.
- :mod:`reachability`: the offline reachability map: build, save, load, query.

Transform convention, everywhere: ``a_T_b`` is the 4x4 pose of frame b expressed in
frame a (pinocchio's ``aMb``); ``world_T_base`` is a base placement. Lengths are in
metres, angles in radians, times in seconds.
"""
