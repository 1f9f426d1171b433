# ROS 2 parameters of trocar's node suite (launch_scripts/trocar_suite.sh passes this file with
# --params-file). Keys are the node names (any namespace); nested keys join with '.' (grid.voxel).
# Override one value on the command line: --ros-args -p grid.voxel:=0.05
capmap_server:
  ros__parameters:
    robots: [g1, h1, h1_2]
    # The reference grid: 2 cm voxels, 100 approach directions, 12 rolls.
    grid: { voxel: 0.02, directions: 100, rolls: 12 }
    build:
      samples: 0             # 0: sample until a doubling adds < 1 % bins
      seed: 1592642202       # the library default (`trocar capmap build` uses it too)
    cache_dir: ""            # empty: $TROCAR_CACHE_DIR, else ~/.cache/trocar
    markers:
      enabled: true
      max_points: 4500       # voxels per MarkerArray message (40 B each: 180 kB)
      max_messages: 48       # all marker messages (latched history); maps are decimated to fit
      alpha: 0.5
    query:
      max_poses: 20000       # larger requests are refused with this limit named

port_planner:
  ros__parameters:
    roll_samples: 12         # roll angles about the shaft per wristed-tool target
    max_targets: 5000
    max_output_poses: 3500   # 56 B per pose: 196 kB per result

placement:
  ros__parameters:
    method: every-port       # every-port | exact | base-mount | base | heuristic
    eval:
      samples: 1000          # IK-verified targets per port when a goal's n_targets is 0
    max_targets: 20000
    plan:
      options_file: ""       # trocar placement options YAML (see config/ros/plan_quick.yaml)
    # Maps as `trocar place` uses them (same cache files): 2 cm, 100 directions, 12 rolls, 2^28 samples.
    grid: { voxel: 0.02, directions: 100, rolls: 12 }
    build:
      samples: 268435456
      seed: 1592642202
    cache_dir: ""
    record: true
    bag_dir: trocar_bags     # one rosbag2 (MCAP) directory per run; relative to the working directory
    result_timeout_s: 900.0
    feedback_wait_s: 1.0
