// Where the package's own files (config/, data/) are, for the defaults of nodelets and tools.
#pragma once

#include <string>

namespace mirror_mocap {

// The package folder: $MIRROR_MOCAP_PACKAGE_DIR if set, else the path rospack knows (an installed
// or sourced workspace), else the source folder this was built from (tools run without sourcing).
std::string packageDirectory();

// packageDirectory() + "/config/" + name, e.g. defaultConfigFile("rig.yaml").
std::string defaultConfigFile(const std::string& name);

}  // namespace mirror_mocap
