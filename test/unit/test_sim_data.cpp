// The simulator's data lookup (sim::dataDirectory): no build path compiled in; the environment
// overrides the program's setting, which overrides the share folder beside the library.
#include <gtest/gtest.h>
#include <stdlib.h>

#include <fstream>
#include <string>

#include "mirror_mocap/sim/face_model.h"
#include "mirror_mocap/sim/sim_data.h"

namespace {

using mirror_mocap::sim::dataDirectory;
using mirror_mocap::sim::libraryDataDirectory;
using mirror_mocap::sim::setDataDirectory;

// Clears MIRROR_MOCAP_DATA_DIR and the set folder for a test, and puts both back afterwards.
class SimDataDirectory : public ::testing::Test {
 protected:
  void SetUp() override {
    if (const char* env = std::getenv("MIRROR_MOCAP_DATA_DIR")) {
      had_env_ = true;
      env_ = env;
    }
    unsetenv("MIRROR_MOCAP_DATA_DIR");
    setDataDirectory("");
  }
  void TearDown() override {
    setDataDirectory("");
    if (had_env_) {
      setenv("MIRROR_MOCAP_DATA_DIR", env_.c_str(), 1);
    } else {
      unsetenv("MIRROR_MOCAP_DATA_DIR");
    }
  }
  bool had_env_ = false;
  std::string env_;
};

TEST_F(SimDataDirectory, TheShareFolderBesideTheLibraryHoldsTheFaceModel) {
  const std::string beside = libraryDataDirectory();
  ASSERT_FALSE(beside.empty());
  EXPECT_NE(beside.find("/share/mirror_mocap/data"), std::string::npos) << beside;
  EXPECT_EQ(dataDirectory(), beside);
  EXPECT_TRUE(std::ifstream(beside + "/face/landmarks.yaml").good()) << beside;
  // The same face as the source tree's data/ (the build tree's share folder links to it).
  const auto face = mirror_mocap::sim::loadFaceModel();
  const auto source_face = mirror_mocap::sim::loadFaceModel(MIRROR_MOCAP_SOURCE_DIR "/data");
  ASSERT_EQ(face.mesh.vertices.size(), source_face.mesh.vertices.size());
  EXPECT_TRUE(face.mesh.vertices.front() == source_face.mesh.vertices.front());
}

TEST_F(SimDataDirectory, TheEnvironmentOverridesTheSetFolderWhichOverridesTheLibrarys) {
  setDataDirectory("/set/by/program");
  EXPECT_EQ(dataDirectory(), "/set/by/program");
  setenv("MIRROR_MOCAP_DATA_DIR", "/set/by/user", 1);
  EXPECT_EQ(dataDirectory(), "/set/by/user");
  setenv("MIRROR_MOCAP_DATA_DIR", "", 1);  // empty: as if unset
  EXPECT_EQ(dataDirectory(), "/set/by/program");
  setDataDirectory("");
  EXPECT_EQ(dataDirectory(), libraryDataDirectory());
}

TEST_F(SimDataDirectory, AMissingFolderIsNamedInTheLoadError) {
  setDataDirectory("/no/such/folder");
  try {
    mirror_mocap::sim::loadFaceModel();
    FAIL() << "loaded a face from a missing folder";
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("/no/such/folder"), std::string::npos) << e.what();
  }
}

}  // namespace
