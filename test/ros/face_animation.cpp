// Rostest of FaceAnimationNodelet: loads the nodelet (through pluginlib), feeds it MarkerArrays of
// the simulator's default layout moved by known ICT weights (the solver's own prediction) and
// checks the published weights, their stamps and names, the rviz bars, the fit residual in the
// diagnostics, LOST markers, a wrong frame and the missing-parameter failure; and the face mesh it
// drives (face_mesh) and a face mesh it cannot use.
#include <gtest/gtest.h>

#include <diagnostic_msgs/DiagnosticArray.h>
#include <nodelet/loader.h>
#include <visualization_msgs/MarkerArray.h>
#include <ros/ros.h>
#include <visualization_msgs/Marker.h>

#include <algorithm>
#include <functional>
#include <map>
#include <string>

#include "mirror_mocap/Blendshapes.h"
#include "mirror_mocap/MarkerArray.h"
#include "mirror_mocap/core/blendshape_solver.h"
#include "mirror_mocap/core/marker_layout.h"
#include "mirror_mocap/ros/conversions.h"
#include "mirror_mocap/sim/ict_face.h"
#include "ros_test_helpers.h"

using namespace mirror_mocap;

namespace {

using mirror_mocap_test::spinUntil;

const std::string kLayout = MIRROR_MOCAP_SOURCE_DIR "/config/simulated_layout.yaml";

MarkerArray markersAt(const core::MarkerLayout& layout, const std::vector<Eigen::Vector3d>& positions, double stamp,
                      const std::string& frame_id) {
  core::MarkerFrame f;
  f.stamp = stamp;
  for (size_t i = 0; i < layout.markers.size(); ++i) {
    core::MarkerState m;
    m.id = layout.markers[i].id;
    m.name = layout.markers[i].name;
    m.head_marker = layout.markers[i].head_marker;
    m.position = positions[i];
    m.status = core::MarkerStatus::Tracked;
    f.markers.push_back(m);
  }
  MarkerArray msg;
  conversions::toMsg(f, msg);
  msg.header.stamp = ros::Time(stamp);
  msg.header.frame_id = frame_id;
  return msg;
}

}  // namespace

TEST(FaceAnimationNodelet, PublishesTheWeightsOfKnownMarkerMotion) {
  ros::NodeHandle nh;
  const std::string name = "/face_animation";
  ros::param::set(name + "/layout_file", kLayout);
  ros::param::set(name + "/temporal_weight", 0.0);
  nodelet::Loader loader(false);
  ASSERT_TRUE(loader.load(name, "mirror_mocap/FaceAnimationNodelet", {}, {}));

  const core::MarkerLayout layout = core::loadLayout(kLayout);
  core::BlendshapeSolverOptions options;
  options.temporal_weight = 0.0;
  const core::BlendshapeSolver model(sim::loadIctFace().basis(), layout, options);
  std::vector<double> truth(model.names().size(), 0.0);
  int jaw = -1, smile = -1;
  for (size_t k = 0; k < model.names().size(); ++k) {
    if (model.names()[k] == "jawOpen") jaw = static_cast<int>(k);
    if (model.names()[k] == "mouthSmile_L") smile = static_cast<int>(k);
  }
  ASSERT_GE(jaw, 0);
  ASSERT_GE(smile, 0);
  truth[jaw] = 0.5;
  truth[smile] = 0.3;

  std::map<double, Blendshapes> received;
  ros::Subscriber sub = nh.subscribe<Blendshapes>(
      "blendshapes", 20, [&](const Blendshapes::ConstPtr& m) { received[m->header.stamp.toSec()] = *m; });
  std::map<double, visualization_msgs::MarkerArray> bars;
  ros::Subscriber bars_sub = nh.subscribe<visualization_msgs::MarkerArray>(
      "blendshape_bars", 20, [&](const visualization_msgs::MarkerArray::ConstPtr& m) {
        if (!m->markers.empty()) bars[m->markers.front().header.stamp.toSec()] = *m;
      });
  std::string residual_mm;
  ros::Subscriber diag = nh.subscribe<diagnostic_msgs::DiagnosticArray>(
      "/diagnostics", 20, [&](const diagnostic_msgs::DiagnosticArray::ConstPtr& a) {
        for (const auto& s : a->status) {
          if (s.name.find("face animation") == std::string::npos) continue;
          for (const auto& kv : s.values) {
            if (kv.key == "fit residual RMS [mm]") residual_mm = kv.value;
          }
        }
      });
  ros::Publisher pub = nh.advertise<MarkerArray>("markers", 20);
  ASSERT_TRUE(spinUntil(
      [&] { return pub.getNumSubscribers() > 0 && sub.getNumPublishers() > 0 && bars_sub.getNumPublishers() > 0; }, 10.0));

  pub.publish(markersAt(layout, model.predictMarkers(std::vector<double>(truth.size(), 0.0)), 10.0, "head"));
  ASSERT_TRUE(spinUntil([&] { return received.count(10.0) > 0; }, 10.0));
  std::vector<Eigen::Vector3d> moved = model.predictMarkers(truth);
  MarkerArray msg = markersAt(layout, moved, 10.1, "head");
  // A LOST marker's stale position must not count.
  msg.markers[5].status = Marker::LOST;
  msg.markers[5].position.x += 0.05;
  pub.publish(msg);
  ASSERT_TRUE(spinUntil([&] { return received.count(10.1) > 0; }, 10.0));

  const Blendshapes& rest = received[10.0];
  EXPECT_EQ(rest.header.frame_id, "head");
  ASSERT_EQ(rest.names, model.names());
  for (float w : rest.weights) EXPECT_NEAR(w, 0.0, 0.01);
  const Blendshapes& active = received[10.1];
  ASSERT_EQ(active.weights.size(), truth.size());
  EXPECT_NEAR(active.weights[jaw], 0.5, 0.02);
  EXPECT_NEAR(active.weights[smile], 0.3, 0.02);
  for (float w : active.weights) {
    EXPECT_GE(w, 0.0f);
    EXPECT_LE(w, 1.0f);
  }

  // The bars: one CUBE per shape, its length the weight (6 cm at 1), and each shape's name.
  ASSERT_TRUE(spinUntil([&] { return bars.count(10.1) > 0; }, 10.0));
  std::map<std::string, std::map<int, visualization_msgs::Marker>> by_ns;
  for (const auto& m : bars[10.1].markers) by_ns[m.ns][m.id] = m;
  ASSERT_EQ(by_ns["blendshape_bars"].size(), truth.size());
  ASSERT_EQ(by_ns["blendshape_names"].size(), truth.size());
  EXPECT_EQ(by_ns["blendshape_bars"][jaw].type, visualization_msgs::Marker::CUBE);
  EXPECT_EQ(by_ns["blendshape_bars"][jaw].header.frame_id, "head");
  EXPECT_NEAR(by_ns["blendshape_bars"][jaw].scale.x, 0.06 * active.weights[jaw], 1e-6);
  EXPECT_NEAR(by_ns["blendshape_bars"][smile].scale.x, 0.06 * active.weights[smile], 1e-6);
  EXPECT_EQ(by_ns["blendshape_names"][jaw].text, "jawOpen");
  EXPECT_EQ(by_ns["blendshape_names"][jaw].type, visualization_msgs::Marker::TEXT_VIEW_FACING);

  // The diagnostics report the fit residual: the markers are the model's own, so it is tiny.
  ASSERT_TRUE(spinUntil([&] { return !residual_mm.empty(); }, 5.0));
  EXPECT_LT(std::stod(residual_mm), 0.1) << residual_mm;

  // Markers in another frame are not head-frame displacements: skipped.
  pub.publish(markersAt(layout, moved, 10.2, "camera_optical_frame"));
  spinUntil([&] { return received.count(10.2) > 0; }, 1.0);
  EXPECT_EQ(received.count(10.2), 0u);
}

TEST(FaceAnimationNodelet, PublishesTheFaceMeshTheMarkersDrive) {
  ros::NodeHandle nh;
  const std::string name = "/face_animation_mesh";
  ros::param::set(name + "/layout_file", kLayout);
  ros::param::set(name + "/face_distance", "euclidean");
  nodelet::Loader loader(false);
  ASSERT_TRUE(loader.load(name, "mirror_mocap/FaceAnimationNodelet", {}, {}));
  const core::MarkerLayout layout = core::loadLayout(kLayout);
  const sim::IctFace ict = sim::loadIctFace();
  const core::BlendshapeSolver model(ict.basis(), layout);
  std::vector<double> jaw(model.names().size(), 0.0);
  jaw[ict.expressionIndex("jawOpen")] = 0.8;

  std::map<double, visualization_msgs::Marker> received;
  ros::Subscriber sub = nh.subscribe<visualization_msgs::Marker>(
      "face_mesh", 20, [&](const visualization_msgs::Marker::ConstPtr& m) { received[m->header.stamp.toSec()] = *m; });
  ros::Publisher pub = nh.advertise<MarkerArray>("markers", 20);
  ASSERT_TRUE(spinUntil([&] { return pub.getNumSubscribers() > 0 && sub.getNumPublishers() > 0; }, 30.0));
  pub.publish(markersAt(layout, model.predictMarkers(std::vector<double>(jaw.size(), 0.0)), 20.0, "head"));
  ASSERT_TRUE(spinUntil([&] { return received.count(20.0) > 0; }, 10.0));
  pub.publish(markersAt(layout, model.predictMarkers(jaw), 20.1, "head"));
  ASSERT_TRUE(spinUntil([&] { return received.count(20.1) > 0; }, 10.0));

  const visualization_msgs::Marker& rest = received[20.0];
  const visualization_msgs::Marker& open = received[20.1];
  EXPECT_EQ(rest.header.frame_id, "head");
  EXPECT_EQ(rest.type, visualization_msgs::Marker::TRIANGLE_LIST);
  ASSERT_EQ(rest.points.size(), 3 * ict.face.mesh.triangles.size());
  ASSERT_EQ(rest.colors.size(), rest.points.size());
  // At rest every corner has the rest colour; with the jaw open the chin moves down (+y, head
  // frame) and turns warm, the forehead stays.
  double rest_red = 0.0, chin_drop = 0.0;
  int warm = 0;
  for (size_t k = 0; k < rest.points.size(); ++k) {
    rest_red = std::max(rest_red, static_cast<double>(rest.colors[k].r));
    if (open.colors[k].r > 0.9f) ++warm;
    chin_drop = std::max(chin_drop, open.points[k].y - rest.points[k].y);
  }
  EXPECT_LT(rest_red, 0.61);
  EXPECT_GT(warm, 100);
  EXPECT_GT(chin_drop, 0.005);
}

TEST(FaceAnimationNodelet, AFaceMeshItCannotUseIsAnError) {
  ros::NodeHandle nh;
  const std::string name = "/face_animation_bad_mesh";
  ros::param::set(name + "/layout_file", kLayout);
  ros::param::set(name + "/face", "/nonexistent/scan.obj");
  diagnostic_msgs::DiagnosticStatus status;
  bool got = false;
  ros::Subscriber diag = nh.subscribe<diagnostic_msgs::DiagnosticArray>("/diagnostics", 20,
                                                                        [&](const diagnostic_msgs::DiagnosticArray::ConstPtr& a) {
                                                                          for (const auto& s : a->status) {
                                                                            if (s.message.find("scan.obj") != std::string::npos) {
                                                                              status = s;
                                                                              got = true;
                                                                            }
                                                                          }
                                                                        });
  nodelet::Loader loader(false);
  ASSERT_TRUE(loader.load(name, "mirror_mocap/FaceAnimationNodelet", {}, {}));
  ASSERT_TRUE(spinUntil([&] { return got; }, 30.0));
  EXPECT_EQ(status.level, diagnostic_msgs::DiagnosticStatus::ERROR);
  EXPECT_NE(status.message.find("face mesh"), std::string::npos) << status.message;
}

TEST(FaceAnimationNodelet, WithoutALayoutItReportsAnError) {
  ros::NodeHandle nh;
  const std::string name = "/face_animation_unconfigured";
  diagnostic_msgs::DiagnosticStatus status;
  bool got = false;
  ros::Subscriber diag = nh.subscribe<diagnostic_msgs::DiagnosticArray>(
      "/diagnostics", 20, [&](const diagnostic_msgs::DiagnosticArray::ConstPtr& a) {
        for (const auto& s : a->status) {
          if (s.name.find("face animation") != std::string::npos && s.message.find("layout_file") != std::string::npos) {
            status = s;
            got = true;
          }
        }
      });
  nodelet::Loader loader(false);
  ASSERT_TRUE(loader.load(name, "mirror_mocap/FaceAnimationNodelet", {}, {}));
  ASSERT_TRUE(spinUntil([&] { return got; }, 10.0));
  EXPECT_EQ(status.level, diagnostic_msgs::DiagnosticStatus::ERROR);
}

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "face_animation_test");
  ros::NodeHandle nh;
  return RUN_ALL_TESTS();
}
