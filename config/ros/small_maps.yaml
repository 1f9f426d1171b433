# Small, fast capability maps (10 cm voxels, 12 directions, 4 rolls, 2·10^5 samples: built in < 1 s) for
# tests and demos. Use after trocar.yaml: --params-file config/ros/trocar.yaml --params-file config/ros/small_maps.yaml
capmap_server:
  ros__parameters:
    robots: [g1, h1]
    grid: { voxel: 0.1, directions: 12, rolls: 4 }
    build: { samples: 200000 }

placement:
  ros__parameters:
    grid: { voxel: 0.1, directions: 12, rolls: 4 }
    build: { samples: 200000 }
    eval: { samples: 100 }
