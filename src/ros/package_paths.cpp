#include "mirror_mocap/ros/package_paths.h"

#include <ros/package.h>

#include <cstdlib>

namespace mirror_mocap {

std::string packageDirectory() {
  if (const char* env = std::getenv("MIRROR_MOCAP_PACKAGE_DIR")) {
    if (*env != '\0') return env;
  }
  // getPath returns "" (and prints nothing fatal) when the package is not on ROS_PACKAGE_PATH.
  std::string path;
  try {
    path = ros::package::getPath("mirror_mocap");
  } catch (...) {
  }
  if (!path.empty()) return path;
  return MIRROR_MOCAP_PACKAGE_SOURCE_DIR;
}

std::string defaultConfigFile(const std::string& name) { return packageDirectory() + "/config/" + name; }

}  // namespace mirror_mocap
