// Where the package's own files (config/, data/) are, for the defaults of nodelets and tools.
#pragma once

#include <string>

namespace mirror_mocap {

// The package's share folder, the first of: $MIRROR_MOCAP_PACKAGE_DIR if set; the share folder
// beside this library (<lib>/../share/mirror_mocap: an install prefix, or a catkin devel space,
// where the build links config/ and data/ to the source's), when it holds config/;
// the path rospack knows. No build path is compiled in, so that an installed or relocated package
// uses its own files.
std::string packageDirectory();

// packageDirectory() + "/config/" + name, e.g. defaultConfigFile("rig.yaml").
std::string defaultConfigFile(const std::string& name);

// Points the simulator's data lookup (sim::dataDirectory) at packageDirectory() + "/data", unless
// $MIRROR_MOCAP_DATA_DIR overrides it. Called by the programs that run the simulator.
void usePackageDataDirectory();

}  // namespace mirror_mocap
