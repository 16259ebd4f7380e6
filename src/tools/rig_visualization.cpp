// Publishes the rig for rviz (latched): the camera's viewing frustum, the two finite mirror
// rectangles and the face box, from a rig file, in the camera frame.
//   rosrun mirror_mocap rig_visualization [_rig_file:=my_rig.yaml]   (default: the package's config/rig.yaml)
#include <ros/ros.h>
#include <visualization_msgs/MarkerArray.h>

#include <Eigen/Core>

#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/ros/conversions.h"
#include "mirror_mocap/ros/package_paths.h"

namespace {

using mirror_mocap::conversions::toPoint;

visualization_msgs::Marker baseMarker(const std::string& frame, const std::string& ns, int id, int type, float r, float g,
                                      float b, float a) {
  visualization_msgs::Marker m;
  m.header.frame_id = frame;
  m.ns = ns;
  m.id = id;
  m.type = type;
  m.action = visualization_msgs::Marker::ADD;
  m.pose.orientation.w = 1.0;
  m.scale.x = m.scale.y = m.scale.z = 1.0;
  m.color.r = r;
  m.color.g = g;
  m.color.b = b;
  m.color.a = a;
  return m;
}

visualization_msgs::Marker lineList(const std::string& frame, const std::string& ns, int id, float r, float g, float b) {
  visualization_msgs::Marker m = baseMarker(frame, ns, id, visualization_msgs::Marker::LINE_LIST, r, g, b, 1.0f);
  m.scale.x = 0.002;  // line width, metres
  return m;
}

visualization_msgs::MarkerArray rigMarkers(const mirror_mocap::core::RigConfig& rig, double frustum_depth) {
  using mirror_mocap::core::MirrorPlane;
  visualization_msgs::MarkerArray out;
  const std::string& frame = rig.camera_frame;

  // Camera frustum: rays through the image corners out to frustum_depth.
  visualization_msgs::Marker frustum = lineList(frame, "camera", 0, 0.9f, 0.9f, 0.9f);
  const auto& cam = rig.camera;
  const Eigen::Vector2d corners[4] = {
      {0.0, 0.0}, {cam.width() - 1.0, 0.0}, {cam.width() - 1.0, cam.height() - 1.0}, {0.0, cam.height() - 1.0}};
  Eigen::Vector3d far[4];
  for (int i = 0; i < 4; ++i) {
    const Eigen::Vector3d ray = cam.pixelToRay(corners[i]);
    far[i] = ray * (frustum_depth / ray.z());
    frustum.points.push_back(toPoint(Eigen::Vector3d::Zero()));
    frustum.points.push_back(toPoint(far[i]));
  }
  for (int i = 0; i < 4; ++i) {
    frustum.points.push_back(toPoint(far[i]));
    frustum.points.push_back(toPoint(far[(i + 1) % 4]));
  }
  out.markers.push_back(frustum);

  // Mirrors: outline plus a translucent plate.
  int id = 0;
  for (const MirrorPlane* m : {&rig.left_mirror, &rig.right_mirror}) {
    const Eigen::Vector3d hu = 0.5 * m->width() * m->axisU(), hv = 0.5 * m->height() * m->axisV();
    const Eigen::Vector3d c[4] = {m->centre() - hu - hv, m->centre() + hu - hv, m->centre() + hu + hv, m->centre() - hu + hv};
    visualization_msgs::Marker outline = lineList(frame, "mirrors", id++, 0.4f, 0.7f, 1.0f);
    for (int i = 0; i < 4; ++i) {
      outline.points.push_back(toPoint(c[i]));
      outline.points.push_back(toPoint(c[(i + 1) % 4]));
    }
    out.markers.push_back(outline);
    visualization_msgs::Marker plate =
        baseMarker(frame, "mirror_plates", id++, visualization_msgs::Marker::TRIANGLE_LIST, 0.4f, 0.7f, 1.0f, 0.25f);
    for (int k : {0, 1, 2, 0, 2, 3}) plate.points.push_back(toPoint(c[k]));
    out.markers.push_back(plate);
  }

  // The face bounding box where candidates are kept.
  visualization_msgs::Marker box = lineList(frame, "face_box", 0, 0.5f, 0.5f, 0.2f);
  const Eigen::Vector3d lo = rig.face_box.min, hi = rig.face_box.max;
  auto corner = [&](int i) {
    return Eigen::Vector3d((i & 1) ? hi.x() : lo.x(), (i & 2) ? hi.y() : lo.y(), (i & 4) ? hi.z() : lo.z());
  };
  for (int i = 0; i < 8; ++i) {
    for (int bit : {1, 2, 4}) {
      if (!(i & bit)) {
        box.points.push_back(toPoint(corner(i)));
        box.points.push_back(toPoint(corner(i | bit)));
      }
    }
  }
  out.markers.push_back(box);
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  ros::init(argc, argv, "rig_visualization");
  ros::NodeHandle nh, pnh("~");
  const std::string rig_file = pnh.param<std::string>("rig_file", mirror_mocap::defaultConfigFile("rig.yaml"));
  double frustum_depth = 0.3;
  pnh.param("frustum_depth", frustum_depth, frustum_depth);
  if (!(frustum_depth > 0.0)) {
    ROS_FATAL("rig_visualization: parameter ~frustum_depth must be positive, got %f", frustum_depth);
    return 2;
  }
  mirror_mocap::core::RigConfig rig;
  try {
    rig = mirror_mocap::core::loadRig(rig_file);
  } catch (const std::exception& e) {
    ROS_FATAL("rig_visualization: parameter ~rig_file: %s", e.what());
    return 2;
  }
  ros::Publisher pub = nh.advertise<visualization_msgs::MarkerArray>("rig/visualization", 1, true);
  pub.publish(rigMarkers(rig, frustum_depth));
  ros::spin();
  return 0;
}
