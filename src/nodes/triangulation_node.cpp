// Standalone node around mirror_mocap/TriangulationNodelet (same topics and parameters).
#include <nodelet/loader.h>
#include <ros/ros.h>

int main(int argc, char** argv) {
  ros::init(argc, argv, "triangulation");
  nodelet::Loader loader;
  const nodelet::M_string remappings(ros::names::getRemappings());
  const nodelet::V_string args(argv + 1, argv + argc);
  if (!loader.load(ros::this_node::getName(), "mirror_mocap/TriangulationNodelet", remappings, args)) {
    ROS_FATAL("could not load mirror_mocap/TriangulationNodelet");
    return 1;
  }
  ros::spin();
  return 0;
}
