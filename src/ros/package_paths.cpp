#include "mirror_mocap/ros/package_paths.h"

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

}  // namespace

std::string packageDirectory() {
  if (const char* env = std::getenv("MIRROR_MOCAP_PACKAGE_DIR")) {
    if (*env != '\0') return env;
  }
  // The files installed beside the package's libraries first: they match them even when ROS_PACKAGE_PATH
  // names another copy of the package, and asking rospack would print errors whenever the
  // workspace is not sourced.
  const std::string beside = sim::libraryShareDirectory();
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
