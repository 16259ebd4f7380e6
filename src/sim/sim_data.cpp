#include "mirror_mocap/sim/sim_data.h"

#include <cstdlib>
#include <mutex>

#include "mirror_mocap/core/run_time_library.h"

namespace mirror_mocap {
namespace sim {
namespace {

std::mutex& dataDirectoryMutex() {
  static std::mutex m;
  return m;
}

std::string& explicitDataDirectory() {
  static std::string dir;
  return dir;
}

}  // namespace

void setDataDirectory(const std::string& dir) {
  const std::lock_guard<std::mutex> lock(dataDirectoryMutex());
  explicitDataDirectory() = dir;
}

std::string libraryShareDirectory() {
  // This library lies beside the core library (a build's devel space, an installed lib folder).
  const std::string library_dir = core::coreLibraryDirectory();
  return library_dir.empty() ? "" : library_dir + "/../share/mirror_mocap";
}

std::string libraryDataDirectory() {
  const std::string share = libraryShareDirectory();
  return share.empty() ? "" : share + "/data";
}

std::string dataDirectory() {
  if (const char* env = std::getenv("MIRROR_MOCAP_DATA_DIR")) {
    if (*env != '\0') return env;
  }
  {
    const std::lock_guard<std::mutex> lock(dataDirectoryMutex());
    if (!explicitDataDirectory().empty()) return explicitDataDirectory();
  }
  return libraryDataDirectory();
}

}  // namespace sim
}  // namespace mirror_mocap
