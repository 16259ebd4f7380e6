<!-- The simulated Mirror MoCap rig, live: camera/image_raw, camera/camera_info,
     ground_truth/markers, ground_truth/blobs and tf camera -> head_truth at the camera rate.
     roslaunch mirror_mocap simulate.launch [num_markers:=300] [expression:=talking] [motion_file:=...] -->
<launch>
  <arg name="rig_file" default="$(find mirror_mocap)/config/rig.yaml" doc="rig file: camera, mirrors, view regions, face box"/>
  <arg name="num_markers" default="300" doc="facial markers, 50..3000 (plus 7 rigid head markers)"/>
  <arg name="seed" default="1" doc="seed of everything random: layout, colours, brightness, motion, noise"/>
  <arg name="noise" default="2.0" doc="Gaussian pixel noise, 8-bit grey levels"/>
  <arg name="motion_file" default="" doc="AnimFace-format CSV of real facial motion; empty: the built-in expression"/>
  <arg name="expression" default="talking" doc="built-in facial motion: talking, jaw_open, smile, pucker, brow_raise, cheek_puff, all, neutral"/>
  <arg name="frames" default="0" doc="frames to publish (0 = endless)"/>
  <arg name="rate_scale" default="1.0" doc="publishing rate as a multiple of the camera rate, in (0, 100]"/>
  <arg name="manager" default="mirror_mocap_manager" doc="name of the nodelet manager to load the simulated rig into"/>
  <arg name="start_manager" default="true" doc="start that manager here (false: load into a running one)"/>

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
