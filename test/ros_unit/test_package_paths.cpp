// Where the ROS tools and nodelets find the package's files: the share folder beside their
// library (in the devel space the build links its items to the source's), with no build path
// compiled in; $MIRROR_MOCAP_PACKAGE_DIR overrides it.
#include <gtest/gtest.h>
#include <limits.h>
#include <stdlib.h>

#include <cstdio>
#include <string>

#include "mirror_mocap/ros/package_paths.h"
#include "mirror_mocap/sim/sim_data.h"

namespace {

std::string realPath(const std::string& path) {
  char buffer[PATH_MAX];
  return realpath(path.c_str(), buffer) ? std::string(buffer) : std::string();
}

// Clears MIRROR_MOCAP_PACKAGE_DIR and MIRROR_MOCAP_DATA_DIR for a test and puts them back afterwards.
class PackagePaths : public ::testing::Test {
 protected:
  void SetUp() override {
    for (Saved& s : saved_) {
      if (const char* v = std::getenv(s.name)) {
        s.set = true;
        s.value = v;
      }
      unsetenv(s.name);
    }
  }
  void TearDown() override {
    mirror_mocap::sim::setDataDirectory("");
    for (const Saved& s : saved_) {
      if (s.set) {
        setenv(s.name, s.value.c_str(), 1);
      } else {
        unsetenv(s.name);
      }
    }
  }
  struct Saved {
    const char* name;
    bool set = false;
    std::string value;
  };
  Saved saved_[2] = {{"MIRROR_MOCAP_PACKAGE_DIR", false, ""}, {"MIRROR_MOCAP_DATA_DIR", false, ""}};
};

TEST_F(PackagePaths, TheShareFolderBesideTheLibraryGivesTheSourcesConfig) {
  const std::string dir = mirror_mocap::packageDirectory();
  EXPECT_NE(dir.find("/share/mirror_mocap"), std::string::npos) << dir;
  EXPECT_EQ(realPath(mirror_mocap::defaultConfigFile("rig.yaml")), realPath(MIRROR_MOCAP_SOURCE_DIR "/config/rig.yaml"));
}

TEST_F(PackagePaths, TheEnvironmentOverridesTheFolder) {
  setenv("MIRROR_MOCAP_PACKAGE_DIR", "/somewhere/mirror_mocap", 1);
  EXPECT_EQ(mirror_mocap::defaultConfigFile("colours.yaml"), "/somewhere/mirror_mocap/config/colours.yaml");
}

TEST_F(PackagePaths, TheSimulatorIsPointedAtThePackagesDataUnlessTheUserSaidOtherwise) {
  setenv("MIRROR_MOCAP_PACKAGE_DIR", "/somewhere/mirror_mocap", 1);
  mirror_mocap::usePackageDataDirectory();
  EXPECT_EQ(mirror_mocap::sim::dataDirectory(), "/somewhere/mirror_mocap/data");
  mirror_mocap::sim::setDataDirectory("");
  setenv("MIRROR_MOCAP_DATA_DIR", "/users/data", 1);
  mirror_mocap::usePackageDataDirectory();
  EXPECT_EQ(mirror_mocap::sim::dataDirectory(), "/users/data");
}

// What a user types in a devel workspace: roslaunch must find exactly one track.launch (it refuses
// a launch file it finds both in the devel share folder and in the source).
TEST(PackageLaunchFiles, RoslaunchFindsOneTrackLaunch) {
  FILE* pipe = popen("roslaunch --files mirror_mocap track.launch 2>&1", "r");
  ASSERT_NE(pipe, nullptr);
  std::string output;
  char buffer[512];
  while (std::fgets(buffer, sizeof(buffer), pipe) != nullptr) output += buffer;
  const int status = pclose(pipe);
  ASSERT_EQ(status, 0) << output;
  // --files lists the launch file and the files it includes: track.launch once.
  std::size_t count = 0;
  for (std::size_t at = output.find("/track.launch"); at != std::string::npos; at = output.find("/track.launch", at + 1)) ++count;
  EXPECT_EQ(count, 1u) << output;
}

}  // namespace
