// core::chooseLayoutSource: the one rule `process` and the tracking nodelet follow when no layout
// is named, and core::clipStem, where the clip's own files are looked for.
#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <functional>
#include <set>
#include <string>

#include "mirror_mocap/core/layout_source.h"

using namespace mirror_mocap::core;

namespace {

const std::string kBuiltIn = "/pkg/config/simulated_layout.yaml";

// A file system holding just `files`.
std::function<bool(const std::string&)> holding(std::set<std::string> files) {
  return [files](const std::string& path) { return files.count(path) > 0; };
}

}  // namespace

TEST(LayoutSource, ClipStemDropsTheLastExtensionAndTrailingSlashes) {
  EXPECT_EQ(clipStem("/data/take1.bag"), "/data/take1");
  EXPECT_EQ(clipStem("/data/take1.v2.mp4"), "/data/take1.v2");
  EXPECT_EQ(clipStem("/data/frames/"), "/data/frames");
  EXPECT_EQ(clipStem("/data.d/frames"), "/data.d/frames");
  EXPECT_EQ(clipStem("take1.bag"), "take1");
  EXPECT_EQ(clipStem("/data/.hidden"), "/data/.hidden");
  EXPECT_EQ(clipStem(""), "");
}

TEST(LayoutSource, APatternsStemIsItsFolders) {
  EXPECT_EQ(clipStem("/data/frames/*.png"), "/data/frames");
  EXPECT_EQ(clipStem("/data/frames//frame_??.png"), "/data/frames");
  EXPECT_EQ(clipStem("frames/[0-9]*.jpg"), "frames");
  EXPECT_EQ(clipStem("/data/take1.d/*.png"), "/data/take1");
  EXPECT_EQ(clipStem("*.png"), "");
  EXPECT_EQ(clipStem("./*.png"), "");
  EXPECT_EQ(clipStem("/*.png"), "");
  // The pattern's folder's layout, as for the folder: frames/*.png -> frames.layout.yaml.
  const LayoutChoice c = chooseLayoutSource("", "/data/frames/*.png", false, kBuiltIn, holding({"/data/frames.layout.yaml"}));
  EXPECT_EQ(c.source, LayoutSource::BesideClip);
  EXPECT_EQ(c.path, "/data/frames.layout.yaml");
  const LayoutChoice none =
      chooseLayoutSource("", "/data/frames/*.png", false, kBuiltIn, holding({"/data/frames/*.layout.yaml"}));
  EXPECT_EQ(none.source, LayoutSource::Initialise);
  EXPECT_NE(none.reason.find("/data/frames.layout.yaml"), std::string::npos) << none.reason;
}

TEST(LayoutSource, AGivenLayoutWinsOverEverything) {
  const LayoutChoice c =
      chooseLayoutSource("/my/layout.yaml", "/data/take1.bag", true, kBuiltIn, holding({"/data/take1.layout.yaml"}));
  EXPECT_EQ(c.source, LayoutSource::Given);
  EXPECT_EQ(c.path, "/my/layout.yaml");
  EXPECT_NE(c.reason.find("/my/layout.yaml"), std::string::npos) << c.reason;
}

TEST(LayoutSource, TheClipsOwnLayoutBesideItComesNext) {
  for (const bool builtin_rig : {true, false}) {
    const LayoutChoice c = chooseLayoutSource("", "/data/take1.bag", builtin_rig, kBuiltIn, holding({"/data/take1.layout.yaml"}));
    EXPECT_EQ(c.source, LayoutSource::BesideClip) << builtin_rig;
    EXPECT_EQ(c.path, "/data/take1.layout.yaml");
    EXPECT_NE(c.reason.find("beside it"), std::string::npos) << c.reason;
  }
  // A folder of images: frames/ -> frames.layout.yaml.
  EXPECT_EQ(chooseLayoutSource("", "/data/frames/", false, kBuiltIn, holding({"/data/frames.layout.yaml"})).path,
            "/data/frames.layout.yaml");
}

TEST(LayoutSource, TheBuiltInRigUsesTheBuiltInLayout) {
  const LayoutChoice c = chooseLayoutSource("", "/data/take1.bag", true, kBuiltIn, holding({"/data/take1.rig.yaml"}));
  EXPECT_EQ(c.source, LayoutSource::BuiltIn);
  EXPECT_EQ(c.path, kBuiltIn);
  // A live stream on the built-in rig too.
  EXPECT_EQ(chooseLayoutSource("", "", true, kBuiltIn, holding({})).source, LayoutSource::BuiltIn);
}

TEST(LayoutSource, ARigOfOnesOwnWithoutALayoutIsInitialised) {
  const LayoutChoice c = chooseLayoutSource("", "/data/take1.bag", false, kBuiltIn, holding({"/data/other.layout.yaml"}));
  EXPECT_EQ(c.source, LayoutSource::Initialise);
  EXPECT_TRUE(c.path.empty());
  EXPECT_NE(c.reason.find("/data/take1.layout.yaml"), std::string::npos) << c.reason;
  const LayoutChoice live = chooseLayoutSource("", "", false, kBuiltIn, holding({".layout.yaml"}));
  EXPECT_EQ(live.source, LayoutSource::Initialise);
  EXPECT_NE(live.reason.find("stream"), std::string::npos) << live.reason;
}

TEST(LayoutSource, TheDefaultExistenceTestReadsTheFileSystem) {
  const std::string stem = ::testing::TempDir() + "/layout_source_clip";
  std::remove((stem + ".layout.yaml").c_str());
  EXPECT_EQ(chooseLayoutSource("", stem + ".bag", false, kBuiltIn).source, LayoutSource::Initialise);
  { std::ofstream(stem + ".layout.yaml") << "markers: []\n"; }
  EXPECT_EQ(chooseLayoutSource("", stem + ".bag", false, kBuiltIn).source, LayoutSource::BesideClip);
  std::remove((stem + ".layout.yaml").c_str());
}
