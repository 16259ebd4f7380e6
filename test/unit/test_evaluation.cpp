// Evaluation figures on hand-made data with known answers: constant offsets, a head pose error,
// deliberate identity swaps of different lengths, stamp pairing and the tracker's counts.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "mirror_mocap/core/evaluation.h"

using namespace mirror_mocap::core;
using namespace mirror_mocap::core::evaluation;

namespace {

constexpr double kRate = 30.0;
constexpr int kMarkers = 10;

// Marker i's neutral head-frame position: a 5 x 2 grid 2 cm apart.
Eigen::Vector3d headPosition(int i, int frame) {
  return Eigen::Vector3d(0.02 * (i % 5), 0.02 * (i / 5), 0.08) + Eigen::Vector3d(0.0, 0.0005 * std::sin(frame * 0.3), 0.0);
}

Eigen::Isometry3d truePose(int frame) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = (Eigen::AngleAxisd(0.01 * frame, Eigen::Vector3d::UnitY()) * Eigen::AngleAxisd(0.2, Eigen::Vector3d::UnitX()))
                   .toRotationMatrix();
  T.translation() = Eigen::Vector3d(0.01, -0.02 + 0.001 * frame, 0.6);
  return T;
}

std::vector<TruthFrame> makeTruth(int frames) {
  std::vector<TruthFrame> out;
  for (int f = 0; f < frames; ++f) {
    TruthFrame t;
    t.markers.frame = static_cast<std::uint32_t>(f);
    t.markers.stamp = 100.0 + f / kRate;
    t.camera_from_head = truePose(f);
    for (int i = 0; i < kMarkers; ++i) {
      MarkerState m;
      m.id = static_cast<std::uint32_t>(20 + i);
      m.position = t.camera_from_head * headPosition(i, f);
      m.status = MarkerStatus::Tracked;
      t.markers.markers.push_back(m);
    }
    out.push_back(t);
  }
  return out;
}

// A perfect result in the head frame with the true pose.
std::vector<ResultFrame> perfectResult(const std::vector<TruthFrame>& truth) {
  std::vector<ResultFrame> out;
  for (const TruthFrame& t : truth) {
    ResultFrame r;
    r.markers.frame = t.markers.frame;
    r.markers.stamp = t.markers.stamp;
    r.has_head_pose = true;
    r.camera_from_head = t.camera_from_head;
    for (const MarkerState& tm : t.markers.markers) {
      MarkerState m = tm;
      m.position = t.camera_from_head.inverse() * tm.position;
      r.markers.markers.push_back(m);
    }
    out.push_back(r);
  }
  return out;
}

}  // namespace

TEST(EvaluationStats, KnownValues) {
  std::vector<double> v;
  for (int k = 20; k >= 1; --k) v.push_back(k);
  const ErrorStats s = computeStats(v);
  EXPECT_EQ(s.count, 20u);
  EXPECT_DOUBLE_EQ(s.mean, 10.5);
  EXPECT_DOUBLE_EQ(s.rms, std::sqrt(2870.0 / 20.0));
  EXPECT_DOUBLE_EQ(s.p95, 19.05);
  EXPECT_DOUBLE_EQ(s.max, 20.0);
  EXPECT_EQ(computeStats({}).count, 0u);
  EXPECT_DOUBLE_EQ(computeStats({3.0}).p95, 3.0);
}

TEST(Evaluation, PerfectResultHasZeroError) {
  const auto truth = makeTruth(40);
  const Report r = evaluate(truth, perfectResult(truth));
  EXPECT_EQ(r.matched_frames, 40u);
  EXPECT_EQ(r.markers, 10u);
  EXPECT_EQ(r.tracked_head.count, 400u);
  EXPECT_LT(r.tracked_head.max, 1e-12);
  EXPECT_LT(r.tracked_camera.max, 1e-12);
  EXPECT_LT(r.rotation.max, 1e-7);
  EXPECT_LT(r.translation.max, 1e-12);
  EXPECT_EQ(r.identity_swaps, 0u);
  EXPECT_DOUBLE_EQ(r.output_fraction, 1.0);
  EXPECT_EQ(r.lost_samples, 0u);
  EXPECT_NEAR(r.stamp_tolerance, 0.5 / kRate, 1e-9);
}

TEST(Evaluation, ConstantOffsetsPerStatus) {
  const auto truth = makeTruth(30);
  auto result = perfectResult(truth);
  for (ResultFrame& rf : result)
    for (MarkerState& m : rf.markers.markers) {
      if (m.id == 21 || m.id == 22) {  // two estimated markers 5 mm off in z
        m.status = MarkerStatus::Estimated;
        m.position.z() += 0.005;
      } else {  // the rest tracked, 2 mm off in x
        m.position.x() += 0.002;
      }
    }
  const Report r = evaluate(truth, result);
  EXPECT_EQ(r.tracked_head.count, 30u * 8u);
  EXPECT_EQ(r.estimated_head.count, 30u * 2u);
  EXPECT_NEAR(r.tracked_head.rms, 0.002, 1e-12);
  EXPECT_NEAR(r.tracked_head.p95, 0.002, 1e-12);
  EXPECT_NEAR(r.tracked_head.max, 0.002, 1e-12);
  EXPECT_NEAR(r.estimated_head.rms, 0.005, 1e-12);
  // True pose: the camera-frame error is the same length.
  EXPECT_NEAR(r.tracked_camera.rms, 0.002, 1e-12);
  EXPECT_NEAR(r.estimated_camera.max, 0.005, 1e-12);
  EXPECT_NEAR(r.tracked_fraction, 0.8, 1e-12);
  EXPECT_NEAR(r.estimated_fraction, 0.2, 1e-12);
  EXPECT_EQ(r.identity_swaps, 0u);  // 2 mm < half the 2 cm spacing
  EXPECT_NEAR(r.frames[5].tracked_rms, 0.002, 1e-12);
  EXPECT_NEAR(r.frames[5].estimated_rms, 0.005, 1e-12);

  const std::string table = summaryTable(r);
  EXPECT_NE(table.find("2.000"), std::string::npos) << table;
  EXPECT_NE(table.find("5.000"), std::string::npos) << table;
  const std::string json = toJson(r);
  EXPECT_NE(json.find("\"rms_m\": 0.002"), std::string::npos) << json.substr(0, 800);
  EXPECT_NE(json.find("\"identity_swaps\": 0"), std::string::npos);
  // Stamps keep sub-millisecond digits even as Unix times.
  EXPECT_NE(json.find("\"stamp_s\": 100.166666667"), std::string::npos) << json.substr(0, 2000);
}

TEST(Evaluation, HeadPoseErrorSeparatesHeadAndCameraFrames) {
  // Identity true pose at 0.5 m; the estimate is rotated 2 degrees about z and shifted 3 mm in y.
  const double theta = 2.0 * M_PI / 180.0;
  std::vector<TruthFrame> truth(5);
  std::vector<ResultFrame> result(5);
  for (int f = 0; f < 5; ++f) {
    TruthFrame& t = truth[static_cast<std::size_t>(f)];
    t.markers.stamp = f * 0.1;
    t.camera_from_head.translation() = Eigen::Vector3d(0, 0, 0.5);
    ResultFrame& r = result[static_cast<std::size_t>(f)];
    r.markers.stamp = t.markers.stamp;
    r.has_head_pose = true;
    r.camera_from_head = t.camera_from_head;
    r.camera_from_head.linear() = Eigen::AngleAxisd(theta, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    for (std::uint32_t id : {0u, 1u}) {
      MarkerState m;
      m.id = id;
      m.status = MarkerStatus::Tracked;
      const Eigen::Vector3d head = id == 0 ? Eigen::Vector3d::Zero() : Eigen::Vector3d(0.1, 0, 0);
      m.position = t.camera_from_head * head;
      t.markers.markers.push_back(m);
      m.position = head;  // the facial motion itself is perfect
      r.markers.markers.push_back(m);
    }
  }
  const Report rep = evaluate(truth, result);
  EXPECT_NEAR(rep.rotation.rms, theta, 1e-9);
  EXPECT_NEAR(rep.translation.rms, 0.0, 1e-12);
  EXPECT_LT(rep.tracked_head.max, 1e-12);
  // Camera frame: the marker 10 cm from the head origin moves along a chord; the one at the origin not.
  const double chord = 2.0 * 0.1 * std::sin(theta / 2.0);
  EXPECT_NEAR(rep.tracked_camera.max, chord, 1e-9);
  EXPECT_NEAR(rep.tracked_camera.rms, chord / std::sqrt(2.0), 1e-9);

  for (ResultFrame& r : result) r.camera_from_head.translation().y() += 0.003;
  const Report shifted = evaluate(truth, result);
  EXPECT_NEAR(shifted.translation.rms, 0.003, 1e-12);
  EXPECT_NEAR(shifted.translation.max, 0.003, 1e-12);

  // The same result given in the camera frame (through the estimated pose) gives the same figures.
  for (ResultFrame& r : result) {
    r.markers_in_head_frame = false;
    for (MarkerState& m : r.markers.markers) m.position = r.camera_from_head * m.position;
  }
  const Report camera = evaluate(truth, result);
  EXPECT_NEAR(camera.tracked_camera.rms, shifted.tracked_camera.rms, 1e-12);
  EXPECT_NEAR(camera.tracked_head.max, 0.0, 1e-12);
}

TEST(Evaluation, IdentitySwapsNeedMoreThanThreeFrames) {
  const auto truth = makeTruth(60);
  auto result = perfectResult(truth);
  // Markers 20 and 21 exchange positions in frames 10..14 (5 frames): a swap for each.
  // Markers 25 and 26 exchange in frames 30..32 (3 frames): not counted.
  // Marker 28 sits on marker 29's truth for exactly 4 frames (40..43): counted.
  auto exchange = [&](int first, int last, std::uint32_t a, std::uint32_t b) {
    for (int f = first; f <= last; ++f) {
      auto& ms = result[static_cast<std::size_t>(f)].markers.markers;
      std::swap(ms[a - 20].position, ms[b - 20].position);
    }
  };
  exchange(10, 14, 20, 21);
  exchange(30, 32, 25, 26);
  for (int f = 40; f <= 43; ++f) {
    auto& ms = result[static_cast<std::size_t>(f)].markers.markers;
    ms[8].position = ms[9].position + Eigen::Vector3d(0.001, 0, 0);
  }
  const Report r = evaluate(truth, result);
  ASSERT_EQ(r.identity_swaps, 3u);
  EXPECT_EQ(r.swapped_markers, 3u);
  EXPECT_EQ(r.swaps[0].marker_id, 20u);
  EXPECT_EQ(r.swaps[0].other_id, 21u);
  EXPECT_EQ(r.swaps[0].first_frame, 10u);
  EXPECT_EQ(r.swaps[0].last_frame, 14u);
  EXPECT_EQ(r.swaps[0].length, 5);
  EXPECT_EQ(r.swaps[1].marker_id, 21u);
  EXPECT_EQ(r.swaps[1].other_id, 20u);
  EXPECT_EQ(r.swaps[2].marker_id, 28u);
  EXPECT_EQ(r.swaps[2].other_id, 29u);
  EXPECT_EQ(r.swaps[2].length, 4);
  EXPECT_EQ(r.frames[12].num_swapped, 2);
  EXPECT_EQ(r.frames[31].num_swapped, 0);
  EXPECT_EQ(r.frames[41].num_swapped, 1);
  // The worst sample: marker 28 on 29's truth + 1 mm, 2 cm from its own.
  EXPECT_NEAR(r.tracked_head.max, 0.021, 1e-9);

  Options strict;
  strict.swap_min_frames = 3;
  EXPECT_EQ(evaluate(truth, result, strict).identity_swaps, 5u);
}

TEST(Evaluation, SwapsWhileTrackedAreCountedApart) {
  const auto truth = makeTruth(40);
  auto result = perfectResult(truth);
  // Marker 20 sits on 21's truth in frames 5..10 while ESTIMATED; marker 23 sits on 24's truth in
  // frames 20..25, TRACKED in frame 22 only.
  for (int f = 5; f <= 10; ++f) {
    auto& ms = result[static_cast<std::size_t>(f)].markers.markers;
    ms[0].position = ms[1].position;
    ms[0].status = MarkerStatus::Estimated;
  }
  for (int f = 20; f <= 25; ++f) {
    auto& ms = result[static_cast<std::size_t>(f)].markers.markers;
    ms[3].position = ms[4].position;
    ms[3].status = f == 22 ? MarkerStatus::Tracked : MarkerStatus::Estimated;
  }
  const Report r = evaluate(truth, result);
  ASSERT_EQ(r.identity_swaps, 2u);
  EXPECT_EQ(r.tracked_identity_swaps, 1u);
  EXPECT_EQ(r.swaps[0].tracked_frames, 0);
  EXPECT_EQ(r.swaps[1].marker_id, 23u);
  EXPECT_EQ(r.swaps[1].tracked_frames, 1);
  EXPECT_NE(toJson(r).find("\"tracked_identity_swaps\": 1"), std::string::npos);
}

TEST(Evaluation, StampPairingCountsAndLostMarkers) {
  const auto truth = makeTruth(20);
  const auto result = perfectResult(truth);
  // Frames 0..9 are 0.3 frame late (paired), 10..14 missing, 15..18 on time, 19 is 0.6 frame late
  // (no truth within half a frame), frame 15 comes twice (the second 0.1 frame late: a duplicate),
  // and one frame lies far outside the clip.
  std::vector<ResultFrame> r;
  auto add = [&](int f, double late_frames) {
    ResultFrame rf = result[static_cast<std::size_t>(f)];
    rf.markers.stamp += late_frames / kRate;
    rf.markers.num_false_tracking = 3;
    rf.markers.num_conflicts = 1;
    rf.markers.markers[0].status = MarkerStatus::Lost;
    rf.markers.markers[0].position.setConstant(std::nan(""));
    rf.markers.markers.pop_back();  // marker 29 absent: counts as lost
    r.push_back(rf);
  };
  for (int f = 0; f < 10; ++f) add(f, 0.3);
  for (int f = 15; f < 19; ++f) add(f, 0.0);
  add(19, 0.6);
  add(15, 0.1);
  add(0, 1000.0);
  const Report rep = evaluate(truth, r);
  EXPECT_EQ(rep.result_frames, 17u);
  EXPECT_EQ(rep.matched_frames, 14u);
  EXPECT_EQ(rep.unmatched_result_frames, 3u);
  EXPECT_TRUE(rep.frames[9].matched);
  EXPECT_FALSE(rep.frames[12].matched);
  EXPECT_TRUE(rep.frames[15].matched);
  EXPECT_FALSE(rep.frames[19].matched);
  EXPECT_EQ(rep.frames[12].num_lost, 10);
  EXPECT_EQ(rep.frames[19].num_lost, 10);
  // 3 of the 9 result markers falsely tracked, 1 conflict, in every paired frame.
  EXPECT_NEAR(rep.false_tracking_rate, 3.0 / 9.0, 1e-12);
  EXPECT_NEAR(rep.conflict_rate, 1.0 / 9.0, 1e-12);
  EXPECT_NEAR(rep.output_fraction, 0.8, 1e-12);
  EXPECT_NEAR(rep.min_output_fraction, 0.8, 1e-12);
  EXPECT_EQ(rep.lost_samples, 28u);
  EXPECT_EQ(rep.max_lost_in_frame, 2);
  EXPECT_EQ(rep.tracked_head.count, 14u * 8u);

  Options loose;
  loose.stamp_tolerance = 0.7 / kRate;
  EXPECT_EQ(evaluate(truth, r, loose).matched_frames, 15u);
  EXPECT_THROW(evaluate({}, r), std::invalid_argument);
}

TEST(Evaluation, PlotsAreWritten) {
  const auto truth = makeTruth(50);
  auto result = perfectResult(truth);
  for (std::size_t f = 0; f < result.size(); ++f) {
    result[f].markers.num_false_tracking = static_cast<std::uint32_t>(f % 4);
    result[f].markers.markers[3].position.x() += 0.001 * (f % 5);
  }
  const Report rep = evaluate(truth, result);
  const std::string dir = ::testing::TempDir() + "/mirror_mocap_eval_plots";
  std::filesystem::remove_all(dir);
  const std::vector<std::string> files = writePlots(rep, dir);
  ASSERT_EQ(files.size(), 3u);
  for (const std::string& f : files) {
    const cv::Mat img = cv::imread(f);
    ASSERT_FALSE(img.empty()) << f;
    EXPECT_EQ(img.cols, 1100);
    // Something besides the white background and grey grid was drawn: coloured pixels.
    cv::Mat hsv;
    cv::cvtColor(img, hsv, cv::COLOR_BGR2HSV);
    std::vector<cv::Mat> ch;
    cv::split(hsv, ch);
    EXPECT_GT(cv::countNonZero(ch[1] > 100), 200) << f;
  }
  std::filesystem::remove_all(dir);
  EXPECT_THROW(writePlots(rep, "/proc/not_a_dir/x"), std::runtime_error);
}

TEST(EvaluationStageTimes, ReadSummedTableJsonAndPlot) {
  const std::string dir = ::testing::TempDir() + "/mirror_mocap_stage_times";
  std::filesystem::create_directories(dir);
  const std::string path = dir + "/times.csv";
  {
    std::ofstream f(path);
    f << "stage,seconds\n# per frame rows\nextraction,0.25\ntracking,0.5\nextraction,0.75\nhead pose,0.5\n";
  }
  const std::vector<StageTime> st = readStageTimes(path);
  ASSERT_EQ(st.size(), 3u);
  EXPECT_EQ(st[0].stage, "extraction");
  EXPECT_DOUBLE_EQ(st[0].seconds, 1.0);
  EXPECT_DOUBLE_EQ(st[1].seconds, 0.5);
  EXPECT_EQ(st[2].stage, "head pose");

  const auto truth = makeTruth(10);
  const Report rep = evaluate(truth, perfectResult(truth));
  const std::string table = summaryTable(rep, st);
  EXPECT_NE(table.find("total 2.000 s, 5.00 frames/s"), std::string::npos) << table;
  EXPECT_NE(table.find("50.00 %"), std::string::npos) << table;  // extraction 1.0 of 2.0 s
  const std::string json = toJson(rep, false, st);
  EXPECT_NE(json.find("{\"stage\": \"tracking\", \"seconds\": 0.5, \"fraction\": 0.25}"), std::string::npos) << json;
  const std::string png = writeStageTimePlot(st, dir);
  EXPECT_FALSE(cv::imread(png).empty());

  {
    std::ofstream f(path);
    f << "extraction,0.25\ntracking,fast\n";
  }
  try {
    readStageTimes(path);
    ADD_FAILURE() << "a bad row was accepted";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(":2:"), std::string::npos) << e.what();
  }
  EXPECT_THROW(readStageTimes(dir + "/missing.csv"), std::runtime_error);
  std::filesystem::remove_all(dir);
}
