// track.launch without layout:= on a recorded clip of another face (simulate --seed 3
// --neutral-start 3 --head-colour 3): the tracking stage initialises the layout from the clip's
// neutral start, writes it and publishes it, the head-pose stage takes it, and the rest of the clip
// is tracked. The head markers come from the colours file's head_colour: 3 (track_launch_init),
// or, with ~automatic, without it: found automatically, as the rigid set once the face moves
// (track_launch_init_automatic).
// Checked against the clip's own ground truth (read from the bag): the layout's markers and head
// markers (automatically: every true head marker among them, and the facial markers among them
// rigid with the true head while watched), then the tracked markers (identity swaps, TRACKED
// error) and the progress on /diagnostics.
#include <gtest/gtest.h>
#include <diagnostic_msgs/DiagnosticArray.h>
#include <ros/ros.h>
#include <rosbag/bag.h>
#include <rosbag/view.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <map>
#include <mutex>
#include <string>
#include <vector>

#include "marker_comparison.h"
#include "mirror_mocap/MarkerArray.h"
#include "mirror_mocap/core/marker_layout.h"
#include "mirror_mocap/core/rigid_transform.h"
#include "mirror_mocap/ros/conversions.h"

namespace {

using mirror_mocap_test::toEigen;
namespace core = mirror_mocap::core;

constexpr double kMatch = 0.0015;  // m: an initialised marker to its true one

// The clip's ground truth: every marker's camera-frame position by id, per stamp.
std::map<ros::Time, std::map<std::uint32_t, Eigen::Vector3d>> readTruth(const std::string& bag_path) {
  std::map<ros::Time, std::map<std::uint32_t, Eigen::Vector3d>> truth;
  rosbag::Bag bag(bag_path, rosbag::bagmode::Read);
  rosbag::View view(bag, rosbag::TopicQuery(std::vector<std::string>{"/ground_truth/markers"}));
  for (const rosbag::MessageInstance& m : view) {
    const mirror_mocap::MarkerArray::ConstPtr markers = m.instantiate<mirror_mocap::MarkerArray>();
    if (!markers) continue;
    auto& frame = truth[markers->header.stamp];
    for (const auto& t : markers->markers) frame[t.id] = toEigen(t.position);
  }
  return truth;
}

}  // namespace

TEST(TrackLaunchInit, InitialisesTheLayoutThenTracks) {
  ros::NodeHandle nh, pnh("~");
  std::string bag_path, truth_layout_path, layout_out;
  ASSERT_TRUE(pnh.getParam("bag", bag_path));
  ASSERT_TRUE(pnh.getParam("truth_layout", truth_layout_path));
  ASSERT_TRUE(pnh.getParam("layout_out", layout_out));
  int frames_expected = 0;
  pnh.param("frames", frames_expected, 80);
  double timeout = 0;
  pnh.param("timeout", timeout, 200.0);
  bool automatic = false;
  pnh.param("automatic", automatic, false);
  const ros::WallTime start = ros::WallTime::now();

  mirror_mocap_test::GraphOutput c;
  mirror_mocap::MarkerArray::ConstPtr published_layout;
  ros::Subscriber layout_sub =
      nh.subscribe<mirror_mocap::MarkerArray>("layout", 1, [&](const mirror_mocap::MarkerArray::ConstPtr& m) {
        std::lock_guard<std::mutex> lock(c.mutex);
        published_layout = m;
      });
  // The tracking stage's diagnostics: its progress while it initialises, then what it made.
  bool saw_progress = false;
  std::string initialised;
  ros::Subscriber diagnostics_sub = nh.subscribe<diagnostic_msgs::DiagnosticArray>(
      "/diagnostics", 100, [&](const diagnostic_msgs::DiagnosticArray::ConstPtr& array) {
        std::lock_guard<std::mutex> lock(c.mutex);
        for (const auto& status : array->status) {
          if (status.name.find("tracking") == std::string::npos) continue;
          saw_progress = saw_progress || status.message.find("initialising the layout: neutral frames") != std::string::npos;
          for (const auto& kv : status.values) {
            if (kv.key == "initialisation" && kv.value.find("layout initialised") != std::string::npos) initialised = kv.value;
          }
        }
      });
  const std::vector<ros::Subscriber> graph = c.subscribe(nh);

  const std::size_t results = static_cast<std::size_t>(std::max(0, frames_expected));
  mirror_mocap_test::spinUntilResults([&] { return c.hasResults(results); }, timeout);

  std::lock_guard<std::mutex> lock(c.mutex);
  ASSERT_TRUE(published_layout) << "no layout published on 'layout'";
  EXPECT_TRUE(saw_progress) << "no initialisation progress on /diagnostics";
  EXPECT_NE(initialised.find(layout_out), std::string::npos) << "diagnostics: '" << initialised << "'";
  ASSERT_GE(static_cast<int>(c.result.size()), frames_expected) << "markers published after the initialisation";

  // The layout written is the one published, written by this run.
  const core::MarkerLayout layout = mirror_mocap::conversions::layoutFromMsg(*published_layout);
  const core::MarkerLayout written = core::loadLayout(layout_out, 254, true);
  ASSERT_EQ(written.markers.size(), layout.markers.size());
  for (std::size_t i = 0; i < layout.markers.size(); ++i) {
    EXPECT_EQ(written.markers[i].id, layout.markers[i].id);
    EXPECT_EQ(written.markers[i].head_marker, layout.markers[i].head_marker);
    EXPECT_LT((written.markers[i].neutral_position - layout.markers[i].neutral_position).norm(), 1e-6);
  }
  const auto written_age = std::filesystem::file_time_type::clock::now() - std::filesystem::last_write_time(layout_out);
  EXPECT_LT(std::chrono::duration<double>(written_age).count(), (ros::WallTime::now() - start).toSec() + 1.0)
      << layout_out << " was not written by this run";

  // The layout against the truth: its head frame has the camera's axes at the stamp of its first
  // frame and its origin at its head markers' centroid. That origin is found by a translation-only
  // alignment (nearest same-colour true markers at shrinking gates), started from the centroids.
  const std::map<ros::Time, std::map<std::uint32_t, Eigen::Vector3d>> truth = readTruth(bag_path);
  const core::MarkerLayout truth_layout = core::loadLayout(truth_layout_path);
  ASSERT_TRUE(truth.count(published_layout->header.stamp)) << "no truth at the layout's stamp";
  const std::map<std::uint32_t, Eigen::Vector3d>& at_start = truth.at(published_layout->header.stamp);
  int true_heads = 0;
  for (const core::MarkerSpec& s : truth_layout.markers) true_heads += s.head_marker;
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  for (const auto& t : at_start) origin += t.second / static_cast<double>(at_start.size());
  for (const core::MarkerSpec& s : layout.markers) origin -= s.neutral_position / static_cast<double>(layout.markers.size());
  for (const double gate : {0.008, 0.004, 0.002, 0.001, 0.001}) {
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    int count = 0;
    for (const core::MarkerSpec& f : layout.markers) {
      double best = gate;
      const Eigen::Vector3d* nearest = nullptr;
      for (const core::MarkerSpec& t : truth_layout.markers) {
        const double d = (f.neutral_position + origin - at_start.at(t.id)).norm();
        if (t.colour_class == f.colour_class && d < best) best = d, nearest = &at_start.at(t.id);
      }
      if (nearest) sum += *nearest - f.neutral_position, ++count;
    }
    if (count > 0) origin = sum / count;
  }
  struct Pair {
    double d;
    std::size_t found;
    std::uint32_t id;
  };
  std::vector<Pair> pairs;
  for (std::size_t f = 0; f < layout.markers.size(); ++f) {
    for (const core::MarkerSpec& t : truth_layout.markers) {
      const double d = (layout.markers[f].neutral_position + origin - at_start.at(t.id)).norm();
      if (d <= kMatch && t.colour_class == layout.markers[f].colour_class) pairs.push_back({d, f, t.id});
    }
  }
  std::sort(pairs.begin(), pairs.end(), [](const Pair& a, const Pair& b) { return a.d < b.d; });
  std::map<std::uint32_t, std::uint32_t> truth_of;  // layout id -> true id
  std::map<std::uint32_t, bool> taken;
  for (const Pair& p : pairs) {
    const std::uint32_t id = layout.markers[p.found].id;
    if (truth_of.count(id) || taken[p.id]) continue;
    truth_of[id] = p.id;
    taken[p.id] = true;
  }
  int head_found = 0, head_right = 0;
  std::vector<std::uint32_t> facial_as_head;  // true ids
  for (const core::MarkerSpec& s : layout.markers) {
    if (!s.head_marker) continue;
    ++head_found;
    const auto it = truth_of.find(s.id);
    const bool matched = it != truth_of.end();
    const bool right = matched && truth_layout.markers[truth_layout.indexOf(it->second)].head_marker;
    head_right += right;
    if (matched && !right) facial_as_head.push_back(it->second);
  }
  std::printf(
      "track.launch, initialised: %zu markers (%d head markers, %d of them true), %zu matched to the %zu true markers "
      "within %.1f mm\n",
      layout.markers.size(), head_found, head_right, truth_of.size(), truth_layout.markers.size(), 1e3 * kMatch);
  EXPECT_EQ(head_right, true_heads);
  if (!automatic) {
    EXPECT_EQ(head_found, true_heads);
  } else {
    // Every head marker is a true marker; the facial ones among them are skin that stayed rigid with
    // the head: over the frames used (neutral and watched), each one's 90th percentile distance
    // from where the true head's rigid motion puts it.
    EXPECT_EQ(head_found, head_right + static_cast<int>(facial_as_head.size())) << "head markers matching no true marker";
    std::vector<Eigen::Vector3d> head_at_start;
    std::vector<std::uint32_t> head_ids;
    for (const core::MarkerSpec& t : truth_layout.markers) {
      if (t.head_marker) head_ids.push_back(t.id), head_at_start.push_back(at_start.at(t.id));
    }
    std::map<std::uint32_t, std::vector<double>> moved;
    std::size_t used = 0;
    for (auto it = truth.find(published_layout->header.stamp); it != truth.end() && used < 150; ++it, ++used) {
      std::vector<Eigen::Vector3d> head_now;
      for (const std::uint32_t id : head_ids) head_now.push_back(it->second.at(id));
      const core::RigidFit fit = core::fitRigidTransform(head_at_start, head_now);
      ASSERT_TRUE(fit.ok);
      for (const std::uint32_t id : facial_as_head)
        moved[id].push_back((it->second.at(id) - fit.isometry() * at_start.at(id)).norm());
    }
    double worst = 0.0;
    for (auto& [id, distances] : moved) {
      std::sort(distances.begin(), distances.end());
      worst = std::max(worst, distances[distances.size() * 9 / 10]);
    }
    std::printf(
        "track.launch, initialised: %zu facial markers among the head markers, moved at most %.3f mm from the head "
        "(90th percentile over %zu frames)\n",
        facial_as_head.size(), 1e3 * worst, used);
    EXPECT_LE(worst, 0.0006);
  }
  // Nearly every marker found is a true one; most true ones are found (some are seen in too few
  // views during the neutral frames).
  EXPECT_GE(truth_of.size(), layout.markers.size() * 97 / 100);
  EXPECT_GE(truth_of.size(), truth_layout.markers.size() * 85 / 100);

  // Tracking after the initialisation, in the camera frame through the estimated head pose.
  mirror_mocap_test::MarkerComparison comparison;
  for (const auto& entry : c.result) {
    const auto truth_it = truth.find(entry.first);
    const auto pose_it = c.head_pose.find(entry.first);
    if (truth_it == truth.end() || pose_it == c.head_pose.end()) continue;
    mirror_mocap::MarkerArray matched = *entry.second;
    matched.markers.clear();
    std::map<std::uint32_t, Eigen::Vector3d> truth_by_id;
    for (const auto& m : entry.second->markers) {
      const auto it = truth_of.find(m.id);
      if (it == truth_of.end()) continue;
      matched.markers.push_back(m);
      matched.markers.back().id = it->second;
      truth_by_id[it->second] = truth_it->second.at(it->second);
    }
    ASSERT_TRUE(comparison.addFrame(matched, pose_it->second, truth_by_id));
  }
  comparison.print("track.launch, initialised");
  ASSERT_GE(comparison.frames(), static_cast<std::size_t>(frames_expected) * 8 / 10);
  EXPECT_EQ(comparison.swaps(), 0);
  EXPECT_LE(comparison.lost(), comparison.samples() / 100);
  EXPECT_GT(comparison.tracked(), 4 * comparison.estimated());
  EXPECT_LT(comparison.trackedRms(), 0.0005);
}

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "track_launch_init_test");
  return RUN_ALL_TESTS();
}
