// track.launch animate:=true face:= target:= on a simulated clip: the face_mesh that comes out is
// the target's (its triangles and vertex count), in the head frame, one for each camera frame the
// graph tracks, and its vertices agree with the retargeting core (core::FaceRetargeter) run here
// on the same markers, frame by frame; the motion carried over is not nothing.
#include <gtest/gtest.h>
#include <ros/ros.h>
#include <sensor_msgs/CameraInfo.h>
#include <visualization_msgs/Marker.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <set>
#include <string>
#include <tuple>
#include <vector>

#include "mirror_mocap/MarkerArray.h"
#include "mirror_mocap/core/face_deformer.h"
#include "mirror_mocap/core/face_retarget.h"
#include "mirror_mocap/core/marker_layout.h"
#include "mirror_mocap/ros/conversions.h"
#include "mirror_mocap/sim/face_model.h"
#include "mirror_mocap/sim/ict_face.h"
#include "ros_test_helpers.h"

using namespace mirror_mocap;
using Inbox = mirror_mocap_test::Inbox<visualization_msgs::Marker>;

namespace {

double medianInterval(std::vector<double> stamps) {
  std::sort(stamps.begin(), stamps.end());
  std::vector<double> steps;
  for (std::size_t k = 1; k < stamps.size(); ++k) steps.push_back(stamps[k] - stamps[k - 1]);
  if (steps.empty()) return 0.0;
  std::nth_element(steps.begin(), steps.begin() + steps.size() / 2, steps.end());
  return steps[steps.size() / 2];
}

}  // namespace

TEST(TrackLaunchTarget, TheTargetsFaceMeshFollowsTheRetargetingCore) {
  ros::NodeHandle nh, pnh("~");
  std::string layout_file, face_file, target_file;
  ASSERT_TRUE(pnh.getParam("layout", layout_file));
  ASSERT_TRUE(pnh.getParam("face", face_file));
  ASSERT_TRUE(pnh.getParam("target", target_file));
  int frames_expected = 0;
  pnh.param("frames", frames_expected, 150);
  double timeout = 0.0;
  pnh.param("timeout", timeout, 120.0);

  mirror_mocap_test::Inbox<MarkerArray> markers(nh, "markers");
  mirror_mocap_test::Inbox<sensor_msgs::CameraInfo> camera(nh, "camera/camera_info");
  Inbox meshes(nh, "face_mesh");
  // Settling: the clip's last frames, what was published by then arrives.
  mirror_mocap_test::spinUntilResults([&] { return meshes.size() >= static_cast<std::size_t>(frames_expected); }, timeout, 1.0);
  const auto marker_msgs = markers.all();
  const auto mesh_msgs = meshes.all();
  const auto camera_msgs = camera.all();
  ASSERT_GE(mesh_msgs.size(), static_cast<std::size_t>(frames_expected)) << "face_mesh messages within " << timeout << " s";

  // The retargeting core on the same layout and meshes, as the launch file's arguments name them.
  const core::MarkerLayout layout = core::loadLayout(layout_file);
  const sim::TriangleMesh face = sim::loadObj(face_file), target = sim::loadObj(target_file);
  const core::FaceDeformer source(face.vertices, face.triangles, layout);
  std::vector<Eigen::Vector3d> source_neutral(source.numVertices());
  for (int v = 0; v < source.numVertices(); ++v) source_neutral[v] = source.neutral().row(v).cast<double>().transpose();
  core::FaceRetargeter retarget(layout, target.vertices, target.triangles,
                                core::vertexPairs(sim::loadIctFace().landmarks_68, source_neutral, target.vertices));

  // The mesh: the target's triangles, each corner its vertex; one message per markers message.
  std::map<double, const visualization_msgs::Marker*> mesh_at;
  for (const auto& m : mesh_msgs) {
    EXPECT_EQ(m->header.frame_id, "head");
    EXPECT_EQ(m->type, visualization_msgs::Marker::TRIANGLE_LIST);
    ASSERT_EQ(m->points.size(), 3 * target.triangles.size());
    mesh_at[m->header.stamp.toSec()] = m.get();
  }
  {
    std::set<std::tuple<double, double, double>> distinct;
    for (const auto& p : mesh_msgs.front()->points) distinct.insert({p.x, p.y, p.z});
    EXPECT_EQ(distinct.size(), target.vertices.size()) << "the target's vertices";
  }
  std::set<double> camera_stamps, marker_stamps;
  for (const auto& c : camera_msgs) camera_stamps.insert(c->header.stamp.toSec());
  for (const auto& m : marker_msgs) marker_stamps.insert(m->header.stamp.toSec());
  std::vector<double> mesh_stamps;
  for (const auto& [stamp, m] : mesh_at) {
    EXPECT_TRUE(marker_stamps.count(stamp)) << "face_mesh at " << stamp << " without markers";
    EXPECT_TRUE(camera_stamps.count(stamp)) << "face_mesh at " << stamp << " without a camera frame";
    mesh_stamps.push_back(stamp);
  }
  // The camera rate: meshes a camera frame apart, for the markers messages from the first mesh on
  // (the nodelet sets the meshes up while the first markers pass). A subscriber that cannot take
  // a 2 MB message every frame on a busy machine misses some (the publisher's queue drops them),
  // so not every one is required.
  const auto in_window = [&](double stamp) { return stamp >= mesh_stamps.front() && stamp <= mesh_stamps.back(); };
  const std::size_t markers_in_window = std::count_if(marker_stamps.begin(), marker_stamps.end(), in_window);
  EXPECT_GE(mesh_at.size(), 0.5 * markers_in_window) << "face meshes for the markers messages since the first";
  std::vector<double> all_camera(camera_stamps.begin(), camera_stamps.end());
  EXPECT_NEAR(medianInterval(mesh_stamps), medianInterval(all_camera), 1e-3) << "the camera rate";

  // Every markers message through the core in order (a LOST marker holds its last displacement),
  // against the published vertices where a mesh came.
  core::MeshVertices expected;
  double worst = 0.0, largest_motion = 0.0;
  std::size_t compared = 0;
  for (const auto& msg : marker_msgs) {
    retarget.deform(conversions::fromMsg(*msg), &expected);
    const auto found = mesh_at.find(msg->header.stamp.toSec());
    if (found == mesh_at.end()) continue;
    const visualization_msgs::Marker& m = *found->second;
    for (std::size_t t = 0; t < target.triangles.size(); ++t) {
      for (int c = 0; c < 3; ++c) {
        const int v = target.triangles[t][c];
        const geometry_msgs::Point& p = m.points[3 * t + c];
        const Eigen::Vector3d got(p.x, p.y, p.z);
        worst = std::max(worst, (got - expected.row(v).cast<double>().transpose()).norm());
        largest_motion = std::max(largest_motion, (got - target.vertices[v]).norm());
      }
    }
    ++compared;
  }
  std::printf(
      "[ target ] %zu face meshes for %zu markers messages since the first; camera frames %.4f s apart, face meshes "
      "%.4f s\n",
      mesh_at.size(), markers_in_window, medianInterval(all_camera), medianInterval(mesh_stamps));
  std::printf(
      "[ target ] %zu face meshes of %zu markers messages compared with the retargeting core: largest vertex "
      "difference %.6f mm, largest displacement %.2f mm\n",
      compared, marker_msgs.size(), 1e3 * worst, 1e3 * largest_motion);
  EXPECT_EQ(compared, mesh_at.size());
  EXPECT_LT(worst, 1e-4);
  EXPECT_GT(largest_motion, 1e-3);
}

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "track_launch_target_test");
  return RUN_ALL_TESTS();
}
