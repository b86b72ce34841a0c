# The L-shaped counter of the benchmarks (bpo_ros/data/l_counter.ply, made by
# scripts/generate_example_clouds from bpo_ros.core.scenes.l_counter). Use on top of
# planner.yaml, as config/washbasin.yaml:
#   ./scripts/demo --fixture config/l_counter.yaml --start 1.5 1.5 0.0
planner_node:
  ros__parameters:
    default_cloud: 'package://bpo_ros/data/l_counter.ply'
    placements:
      # The floor in the L's inner corner, where the robot can stand.
      region: [0.4, 0.4, 2.6, 2.8]
