<?xml version="1.0"?>
<package format="3">
  <name>mirror_mocap</name>
  <version>0.1.0</version>
  <description>
    Dense 3D facial motion capture from one video camera and two mirrors
    (the Mirror MoCap method of Lin and Ouhyoung, 2005): marker extraction, mirrored-epipolar
    triangulation, Kalman head-pose estimation on tf2 and marker tracking with error rectification,
    as nodelets over a ROS-free core library, with a ground-truth simulator of the rig.
  </description>
  <maintainer email="mirror_mocap@example.org">mirror_mocap maintainers</maintainer>
  <license>BSD-3-Clause</license>

  <buildtool_depend>catkin</buildtool_depend>

  <build_depend>message_generation</build_depend>
  <build_export_depend>message_runtime</build_export_depend>
  <exec_depend>message_runtime</exec_depend>

  <depend>roscpp</depend>
  <depend>nodelet</depend>
  <depend>pluginlib</depend>
  <depend>std_msgs</depend>
  <depend>sensor_msgs</depend>
  <depend>geometry_msgs</depend>
  <depend>visualization_msgs</depend>
  <depend>diagnostic_msgs</depend>
  <depend>diagnostic_updater</depend>
  <depend>dynamic_reconfigure</depend>
  <depend>tf2</depend>
  <depend>tf2_ros</depend>
  <depend>tf2_msgs</depend>
  <depend>cv_bridge</depend>
  <depend>image_transport</depend>
  <depend>rosbag</depend>
  <depend>eigen</depend>
  <depend>libopencv-dev</depend>
  <!-- Video files are decoded through FFmpeg's libraries (src/video); Debian libavformat-dev,
       libavcodec-dev, libavutil-dev, libswscale-dev -->
  <depend>ffmpeg</depend>
  <build_depend>pkg-config</build_depend>
  <depend>boost</depend>
  <depend>yaml-cpp</depend>
  <!-- glTF export (core/gltf_export.h); Debian libtinygltf-dev -->
  <depend>libtinygltf-dev</depend>
  <depend>assimp</depend>
  <depend>tinyobjloader</depend>
  <depend>libhwy-dev</depend>

  <!-- Started by the launch files: rosbag play/record, tf2_ros's static_transform_publisher (above)
       and rviz (track.launch rviz:=true). -->
  <exec_depend>rviz</exec_depend>

  <test_depend>rostest</test_depend>
  <test_depend>gtest</test_depend>
  <!-- The YAML agreement test reads every config file with Python's yaml too. -->
  <test_depend>python3-yaml</test_depend>
  <!-- The install test resolves track.launch from the installed package. -->
  <test_depend>roslaunch</test_depend>

  <export>
    <nodelet plugin="${prefix}/nodelet_plugins.xml"/>
  </export>
</package>
