// Where the simulator's shipped data (face mesh, landmark table) lives.
#pragma once

#include <string>

namespace mirror_mocap {
namespace sim {

// The package's data/ folder (override with the environment variable MIRROR_MOCAP_DATA_DIR).
std::string dataDirectory();

}  // namespace sim
}  // namespace mirror_mocap
