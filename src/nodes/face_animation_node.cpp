// Standalone face_animation_node: loads mirror_mocap/FaceAnimationNodelet in its own process.
#include <nodelet/loader.h>
#include <ros/ros.h>

int main(int argc, char** argv) {
  ros::init(argc, argv, "face_animation");
  nodelet::Loader loader;
  const nodelet::M_string remappings(ros::names::getRemappings());
  const nodelet::V_string args(argv + 1, argv + argc);
  if (!loader.load(ros::this_node::getName(), "mirror_mocap/FaceAnimationNodelet", remappings, args)) {
    ROS_FATAL("could not load mirror_mocap/FaceAnimationNodelet");
    return 1;
  }
  ros::spin();
  return 0;
}
