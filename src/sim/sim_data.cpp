#include "mirror_mocap/sim/sim_data.h"

#include <cstdlib>

namespace mirror_mocap {
namespace sim {

std::string dataDirectory() {
  // An installed or relocated package can point at its data with MIRROR_MOCAP_DATA_DIR.
  if (const char* env = std::getenv("MIRROR_MOCAP_DATA_DIR")) return env;
  return MIRROR_MOCAP_DATA_DIR;
}

}  // namespace sim
}  // namespace mirror_mocap
