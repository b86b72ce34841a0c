# The bundled example: the paper's washbasin (bpo_ros/data/washbasin.ply, made by
# scripts/generate_example_clouds from bpo_ros.core.scenes.washbasin). Use on top of
# planner.yaml:
#   plan --cloud package://bpo_ros/data/washbasin.ply --params config/planner.yaml \
#        --params config/washbasin.yaml
planner_node:
  ros__parameters:
    default_cloud: 'package://bpo_ros/data/washbasin.ply'
    surface:
      # The insides of the three basins and everything below the counter's rim (the front
      # apron) are left out, as in the paper: boxes of xmin, ymin, zmin, xmax, ymax, zmax.
      exclusion_boxes: [
        -0.81, -0.14, 0.68, -0.39, 0.16, 0.835,
        -0.21, -0.14, 0.68, 0.21, 0.16, 0.835,
        0.39, -0.14, 0.68, 0.81, 0.16, 0.835,
        -1.0, -0.26, 0.0, 1.0, 0.26, 0.835]
    placements:
      # The paper's 3.3 m x 1.5 m candidate rectangle in front of the counter.
      region: [-1.65, -1.71, 1.65, -0.21]
