# Metadata of one capability (reachability) map: a voxel grid over the arm's workspace, expressed in
# the robot base frame B (the pelvis link), where every voxel holds bins of tool directions x rolls
# that inverse kinematics reached while sampling.
#
# header.frame_id is the base frame the grid is expressed in, named <robot>/<base frame> (e.g. "g1/pelvis":
# the robot model, not a placed humanoid <robot>_<i>); capmap_server puts it on /tf_static at the world
# origin. header.stamp is when the map was loaded.

std_msgs/Header header

string robot               # humanoid name, as in robots/<name>/robot.yaml
string arm                 # arm name within the robot, e.g. "left" or "right"
string model_hash          # hash of the kinematic model (URDF + robot.yaml) the map was computed for
string file_hash           # hash of the map file's contents

float64 voxel_size         # edge length of one cubic voxel [m]
uint32 n_directions        # number of discretised approach directions per voxel
uint32 n_rolls             # number of discretised roll angles per direction
geometry_msgs/Point origin # position of the grid's minimum corner in the base frame [m]
uint32[3] dims             # voxel counts along x, y, z

uint64 reachable_bins      # number of (voxel, direction, roll) bins reached at least once
uint64 reachable_voxels    # number of voxels with at least one reached bin
uint64 samples             # number of IK / FK samples drawn to build the map

# Convergence curve: after convergence_samples[i] samples, convergence_reachable_bins[i] bins had been
# reached. Both arrays have the same length (possibly 0).
uint64[] convergence_samples
uint64[] convergence_reachable_bins

bool mirrored              # true when this map was derived from the other arm's map by the mirror S = diag(1, -1, 1)
