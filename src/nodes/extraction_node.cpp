// Standalone ExtractionNodelet in its own process (same topics and parameters).
#include <nodelet/loader.h>
#include <ros/ros.h>

int main(int argc, char** argv) {
  ros::init(argc, argv, "extraction");
  nodelet::Loader loader;
  nodelet::M_string remappings(ros::names::getRemappings());
  nodelet::V_string args(argv + 1, argv + argc);
  if (!loader.load(ros::this_node::getName(), "mirror_mocap/ExtractionNodelet", remappings, args)) {
    ROS_FATAL("could not load mirror_mocap/ExtractionNodelet");
    return 1;
  }
  ros::spin();
  return 0;
}
