// End to end on a rig the package does not ship: simulate --random-rig writes the clip and its
// rig file, process reads that file beside the clip (the drawn camera is 1280x720, which the
// built-in rig's 720x480 would refuse), and evaluate's figures hold: no identity swap while
// TRACKED and a TRACKED error near the built-in rig's.
#include <gtest/gtest.h>
#include <ros/ros.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iterator>
#include <string>
#include <sys/wait.h>

#include "mirror_mocap/core/rig.h"

using namespace mirror_mocap;

namespace {
std::string bin;  // devel/lib/mirror_mocap, where this test's executable lies beside the tools
int run(const std::string& command) {
  const int status = std::system((command + " > /dev/null 2>&1").c_str());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}
// The number after the first `key` at or after `from` in evaluate's JSON (its per-frame series
// holds nulls, which OpenCV's JSON reader refuses); NaN when absent.
double numberAfter(const std::string& text, const std::string& key, std::size_t from = 0) {
  const std::size_t at = from == std::string::npos ? from : text.find(key, from);
  return at == std::string::npos ? std::nan("") : std::strtod(text.c_str() + at + key.size(), nullptr);
}
// Rig 1 draws a 1280x720 camera; the face is another person's, moved by a recorded motion.
constexpr const char* kRigSeed = "1";
// TRACKED RMS (head frame) and TRACKED share it must keep: about one and a half times the error
// and a little under the share this clip has had, so that a regression of either shows.
constexpr double kMaxTrackedRmsMm = 0.2;
constexpr double kMinTrackedShare = 0.8;
}  // namespace

TEST(RandomRigClip, ProcessReadsTheRigBesideTheClipAndTracks) {
  char tmpl[] = "/tmp/mirror_mocap_random_rig_XXXXXX";
  ASSERT_NE(mkdtemp(tmpl), nullptr);
  const std::string dir = tmpl;
  const std::string clip = dir + "/clip.bag", result = dir + "/result.bag", json = dir + "/evaluation.json";
  const std::string motion = std::string(MIRROR_MOCAP_SOURCE_DIR) + "/test/data/animface_bournemouth/JawMoCap.csv";
  ASSERT_EQ(run(bin + "simulate --out " + clip + " --random-rig " + kRigSeed + " --seed " + kRigSeed + " --identity " + kRigSeed +
                " --frames 150 --motion " + motion + " --motion-start 4"),
            0);
  const core::RigConfig rig = core::loadRig(dir + "/clip.rig.yaml");
  EXPECT_EQ(rig.camera.width(), 1280);
  ASSERT_EQ(run(bin + "process " + clip + " --out " + result + " --no-progress"), 0);
  ASSERT_EQ(run(bin + "evaluate --truth " + clip + " --result " + result + " --json " + json), 0);
  std::ifstream in(json);
  ASSERT_TRUE(in.good());
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_EQ(numberAfter(text, "\"matched_frames\": "), 150.0);
  EXPECT_EQ(numberAfter(text, "\"identity_swaps\": "), 0.0);
  const double tracked_rms_mm = 1e3 * numberAfter(text, "\"rms_m\": ", text.find("\"error_head_frame\": {\"tracked\""));
  const double tracked_share = numberAfter(text, "\"tracked_fraction\": ");
  std::printf("random rig %s: TRACKED RMS %.3f mm, %.1f %% tracked\n", kRigSeed, tracked_rms_mm, 100.0 * tracked_share);
  EXPECT_LT(tracked_rms_mm, kMaxTrackedRmsMm);
  EXPECT_GT(tracked_share, kMinTrackedShare);
  EXPECT_EQ(run("rm -rf " + dir), 0);
}

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "random_rig_clip_test", ros::init_options::AnonymousName);
  const std::string self = argv[0];
  bin = self.substr(0, self.find_last_of('/') + 1);
  return RUN_ALL_TESTS();
}
