#include "mirror_mocap/ros/package_paths.h"

#include <dlfcn.h>
#include <ros/package.h>
#include <sys/stat.h>

#include <cstdlib>

#include "mirror_mocap/sim/sim_data.h"

namespace mirror_mocap {
namespace {

bool isDirectory(const std::string& path) {
  struct stat st {};
  return stat(path.c_str(), &st) == 0 && S_ISDIR(st.st_mode);
}

// <folder of libmirror_mocap_ros.so>/../share/mirror_mocap, or "" when the library's path is unknown.
std::string libraryShareDirectory() {
  static const char anchor = 0;  // dladdr names the object holding this library's own variable
  Dl_info info{};
  if (dladdr(&anchor, &info) == 0 || info.dli_fname == nullptr) return "";
  const std::string library = info.dli_fname;
  const std::string::size_type slash = library.find_last_of('/');
  const std::string library_dir = slash == std::string::npos ? "." : library.substr(0, slash);
  return library_dir + "/../share/mirror_mocap";
}

}  // namespace

std::string packageDirectory() {
  if (const char* env = std::getenv("MIRROR_MOCAP_PACKAGE_DIR")) {
    if (*env != '\0') return env;
  }
  // The files that came with this very library first: they match it even when ROS_PACKAGE_PATH
  // names another copy of the package, and asking rospack would print errors whenever the
  // workspace is not sourced.
  const std::string beside = libraryShareDirectory();
  if (!beside.empty() && isDirectory(beside + "/config")) return beside;
  std::string path;
  try {
    path = ros::package::getPath("mirror_mocap");
  } catch (...) {
  }
  // Nothing found: the library's share folder, so that the error about a missing file names it.
  return path.empty() ? beside : path;
}

std::string defaultConfigFile(const std::string& name) { return packageDirectory() + "/config/" + name; }

void usePackageDataDirectory() {
  const char* env = std::getenv("MIRROR_MOCAP_DATA_DIR");
  if (env != nullptr && *env != '\0') return;
  sim::setDataDirectory(packageDirectory() + "/data");
}

}  // namespace mirror_mocap
