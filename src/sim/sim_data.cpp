#include "mirror_mocap/sim/sim_data.h"

#include <dlfcn.h>

#include <cstdlib>
#include <mutex>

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
  // The path the dynamic loader opened this library from: dladdr names the object holding an
  // address, here one of this library's own variables.
  static const char anchor = 0;
  Dl_info info{};
  if (dladdr(&anchor, &info) == 0 || info.dli_fname == nullptr) return "";
  const std::string library = info.dli_fname;
  const std::string::size_type slash = library.find_last_of('/');
  const std::string library_dir = slash == std::string::npos ? "." : library.substr(0, slash);
  return library_dir + "/../share/mirror_mocap";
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
