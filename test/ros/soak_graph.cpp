// A short soak of the nodelet graph of track.launch (extraction, triangulation, head pose,
// tracking; loaded in this process, intra-process): 900 simulated frames at 30 fps (30 s). No
// frame may be dropped, the backlog between image and MarkerArray must stay bounded (a queue
// that grows would pass 10 within 900 frames), and resident memory must not grow after the first
// 10 % of the frames by more than 4 MB: a leak of 5 kB a frame (a small message) would exceed it. The long runs are
// `rosrun mirror_mocap soak` (README, Reliability).
#include <gtest/gtest.h>

#include <ros/ros.h>

#include <cstdio>
#include <string>

#include "../../src/tools/soak_graph.h"
#include "ros_test_helpers.h"

using namespace mirror_mocap;

TEST(Soak, ThirtySecondsAt30FpsDropNoFrameAndMemoryStaysFlat) {
  soak::SoakOptions options;
  options.frames = 900;
  options.rate_hz = 30.0;
  options.clip_frames = 60;
  options.rig_file = std::string(MIRROR_MOCAP_SOURCE_DIR) + "/config/rig.yaml";
  options.colours_file = std::string(MIRROR_MOCAP_SOURCE_DIR) + "/config/colours.yaml";
  soak::SoakGraph graph(options);
  const soak::SoakReport r = graph.run();
  std::printf(
      "[soak] %llu frames in, %llu MarkerArrays out, dropped %llu; backlog max %llu; RSS start %.1f MB, "
      "after 10%% %.1f MB, end %.1f MB; latency median %.2f ms, p95 %.2f ms, max %.2f ms; tracked %.1f %%\n",
      static_cast<unsigned long long>(r.frames_in), static_cast<unsigned long long>(r.markers_out),
      static_cast<unsigned long long>(r.dropped), static_cast<unsigned long long>(r.max_in_flight), r.rss_start_kb / 1024.0,
      r.rss_warm_kb / 1024.0, r.rss_end_kb / 1024.0, r.latencyQuantile(0.5), r.latencyQuantile(0.95), r.latencyMax(),
      100.0 * r.tracked_fraction);
  EXPECT_EQ(r.frames_in, 900u);
  EXPECT_EQ(r.markers_out, 900u);
  EXPECT_EQ(r.dropped, 0u);
  EXPECT_EQ(r.blobs_out, 900u);
  EXPECT_EQ(r.head_out, 900u);
  EXPECT_LE(r.max_in_flight, 10u) << "the backlog between image and MarkerArray grew";
  EXPECT_EQ(r.in_flight_end, 0u);
  EXPECT_LT(r.rss_end_kb - r.rss_warm_kb, 4 * 1024) << "resident memory grew while the graph ran";
  // The graph really tracked the face (not an idle pipeline passing empty arrays).
  EXPECT_GT(r.tracked_fraction, 0.8);
}

int main(int argc, char** argv) { return mirror_mocap_test::runTestsWithSpinner(argc, argv, "soak_test", 1); }
