// Standalone TrackingNodelet (same parameters and topics, in its own process).
#include <nodelet/loader.h>
#include <ros/ros.h>

int main(int argc, char** argv) {
  ros::init(argc, argv, "tracking");
  nodelet::Loader loader;
  const nodelet::M_string remappings(ros::names::getRemappings());
  const nodelet::V_string nodelet_argv;
  if (!loader.load(ros::this_node::getName(), "mirror_mocap/TrackingNodelet", remappings, nodelet_argv)) {
    ROS_FATAL("could not load mirror_mocap/TrackingNodelet");
    return 1;
  }
  ros::spin();
  return 0;
}
