// Where the package's own files (config/, data/) are, for the defaults of nodelets and tools.
#pragma once

#include <string>

namespace mirror_mocap {

// The package folder: $MIRROR_MOCAP_PACKAGE_DIR if set, else the source folder this was built from
// while it exists (tools then run without a sourced workspace), else the path rospack knows (an
// installed package).
std::string packageDirectory();

// packageDirectory() + "/config/" + name, e.g. defaultConfigFile("rig.yaml").
std::string defaultConfigFile(const std::string& name);

}  // namespace mirror_mocap
