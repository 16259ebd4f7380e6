// Where the simulator's shipped data (face mesh, landmark table) lives.
#pragma once

#include <string>

namespace mirror_mocap {
namespace sim {

// The package's data/ folder (override with the environment variable MIRROR_MOCAP_DATA_DIR).
std::string dataDirectory();
// The package's default rig file (config/rig.yaml beside data/).
std::string defaultRigFile();

}  // namespace sim
}  // namespace mirror_mocap
