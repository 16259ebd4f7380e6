<!-- The simulated Mirror MoCap rig, live: camera/image_raw, camera/camera_info,
     ground_truth/markers, ground_truth/blobs and tf camera -> head_truth at the camera rate.
     roslaunch mirror_mocap simulate.launch [num_markers:=300] [expression:=talking] [motion_file:=...] -->
<launch>
  <arg name="rig_file" default="$(find mirror_mocap)/config/rig.yaml"/>
  <arg name="num_markers" default="300"/>
  <arg name="seed" default="1"/>
  <arg name="noise" default="2.0"/>
  <arg name="motion_file" default=""/>
  <arg name="expression" default="talking"/>
  <arg name="frames" default="0"/>
  <arg name="rate_scale" default="1.0"/>
  <arg name="manager" default="mirror_mocap_manager"/>
  <arg name="start_manager" default="true"/>

  <node if="$(arg start_manager)" pkg="nodelet" type="nodelet" name="$(arg manager)" args="manager" output="screen"/>
  <node pkg="nodelet" type="nodelet" name="simulated_rig" args="load mirror_mocap/SimulatedRigNodelet $(arg manager)" output="screen">
    <param name="rig_file" value="$(arg rig_file)"/>
    <param name="num_markers" value="$(arg num_markers)"/>
    <param name="seed" value="$(arg seed)"/>
    <param name="noise" value="$(arg noise)"/>
    <param name="motion_file" value="$(arg motion_file)"/>
    <param name="expression" value="$(arg expression)"/>
    <param name="frames" value="$(arg frames)"/>
    <param name="rate_scale" value="$(arg rate_scale)"/>
  </node>
</launch>
