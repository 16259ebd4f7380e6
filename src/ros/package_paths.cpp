#include "mirror_mocap/ros/package_paths.h"

#include <ros/package.h>

#include <cstdlib>
#include <fstream>

namespace mirror_mocap {

std::string packageDirectory() {
  if (const char* env = std::getenv("MIRROR_MOCAP_PACKAGE_DIR")) {
    if (*env != '\0') return env;
  }
  // The folder this was built from, while it exists (a source build); asking rospack first would
  // print errors whenever the workspace is not sourced.
  const std::string source = MIRROR_MOCAP_PACKAGE_SOURCE_DIR;
  if (std::ifstream(source + "/package.xml").good()) return source;
  std::string path;
  try {
    path = ros::package::getPath("mirror_mocap");
  } catch (...) {
  }
  return path.empty() ? source : path;
}

std::string defaultConfigFile(const std::string& name) { return packageDirectory() + "/config/" + name; }

}  // namespace mirror_mocap
