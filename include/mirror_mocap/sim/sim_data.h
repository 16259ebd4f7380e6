// Where the simulator's shipped data (face mesh, landmark table) lives.
#pragma once

#include <string>

namespace mirror_mocap {
namespace sim {

// The package's data/ folder, the first of:
//   1. $MIRROR_MOCAP_DATA_DIR (a user's override),
//   2. the folder given to setDataDirectory() (the ROS tools pass the package's share folder),
//   3. libraryDataDirectory(): the share folder beside this library.
// No build path is compiled in, so that an installed or relocated package finds its own data.
std::string dataDirectory();

// Sets (2) above; an empty string clears it.
void setDataDirectory(const std::string& dir);

// <folder of libmirror_mocap_sim.so>/../share/mirror_mocap: the install prefix's share folder, or in
// a catkin devel space the folder where the build links the source's config/ and data/ (the
// folders the code reads). The package's libraries are installed side by side, so it is every library's share folder.
// Empty when the library's own path cannot be found.
std::string libraryShareDirectory();

// libraryShareDirectory() + "/data" (empty when that is empty).
std::string libraryDataDirectory();

}  // namespace sim
}  // namespace mirror_mocap
