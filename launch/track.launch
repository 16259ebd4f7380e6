<!-- The whole Mirror MoCap pipeline in one nodelet manager:
       extraction -> triangulation -> head pose (tf2) -> tracking.
     With no arguments it runs on the built-in simulated rig. Without layout:= it decides as process
     does: a bag's own CLIP.layout.yaml beside it, else the built-in layout on the built-in rig (no
     rig:=), else it first initialises the layout from the stream's neutral start (as init_layout
     does), writes it to layout_out:= and then tracks.
       roslaunch mirror_mocap track.launch                      # simulated rig
       roslaunch mirror_mocap track.launch camera:=/my_camera   # live camera: /my_camera/image_raw + camera_info
       roslaunch mirror_mocap track.launch bag:=/path/clip.bag rig:=/path/rig.yaml  # recorded clip (use_sim_time):
                                                                 # /path/clip.layout.yaml if there, else initialised and written there
       roslaunch mirror_mocap track.launch bag:=/path/clip.bag layout:=/path/clip.layout.yaml   # reuse it
       roslaunch mirror_mocap track.launch video:=/path/clip.mp4 rig:=/path/rig.yaml   # a video file
       roslaunch mirror_mocap track.launch video:='/path/frames/*.png' fps:=30          # image files
       roslaunch mirror_mocap track.launch rviz:=true           # and show it in rviz
       roslaunch mirror_mocap track.launch animate:=true        # and ARKit blendshape weights on /blendshapes
                                                                 # and the driven face mesh on /face_mesh
       roslaunch mirror_mocap track.launch animate:=true face:=/path/scan.obj target:=/path/other.obj target_landmarks:=/path/pairs.yaml
       roslaunch mirror_mocap track.launch extraction_machine:=camhost extraction_env_loader:=/ws/devel/env.sh
                                                                 # camera and extraction on camhost: only blobs cross the network -->
<launch>
  <arg name="camera" default="" doc="namespace of a live camera publishing image_raw and camera_info; empty: simulated rig (or the bag)"/>
  <arg name="bag" default="" doc="a recorded clip to play instead of a camera (topics /camera/image_raw, /camera/camera_info)"/>
  <arg name="video" default="" doc="a video file, a folder or a glob of image files to play as the camera (camera model from rig)"/>
  <arg name="fps" default="0" doc="video:= frame rate (images need it; 0 takes a video's own rate)"/>
  <arg name="video_delay" default="0.5" doc="video:= seconds to wait before the first frame (lets subscribers connect)"/>
  <arg name="video_wait_for_subscribers" default="0" doc="video:= subscribers of the image topic to wait for before the first frame"/>
  <arg name="rviz" default="false" doc="open rviz with the package's view"/>
  <arg name="rig" default="" doc="rig file: mirrors, view regions, face box (and camera for the simulator); empty: the built-in simulated rig, config/rig.yaml"/>
  <arg name="colours" default="$(find mirror_mocap)/config/colours.yaml" doc="colour classes of the markers"/>
  <arg name="layout" default="" doc="marker layout: ids, colours, head markers, neutral positions; empty: as process decides (core::chooseLayoutSource): a bag's own CLIP.layout.yaml beside it, else the built-in simulated face's layout on the built-in rig (no rig:=) or the simulated rig, otherwise one initialised from the stream's first frames (a neutral face with slow head motion), written to layout_out"/>
  <arg name="layout_out" default="" doc="where the initialised layout is written (no layout:=); empty: beside the bag as CLIP.layout.yaml (unless that exists), otherwise $ROS_HOME/mirror_mocap/layout-DATE-TIME.yaml"/>
  <arg name="manager" default="mirror_mocap_manager" doc="name of the nodelet manager the stages are loaded into (unless standalone)"/>
  <arg name="camera_frame" default="camera_optical_frame" doc="tf frame of the camera (optical: x right, y down, z forward); parent of the head frame"/>
  <arg name="head_frame" default="head" doc="tf frame published for the estimated head pose"/>
  <arg name="sim_frames" default="0" doc="simulated rig: frames to publish (0 = endless)"/>
  <arg name="sim_seed" default="1" doc="simulated rig: random seed (must match the layout's)"/>
  <arg name="sim_head_distance" default="0.55" doc="simulated rig: distance of the neutral head centre from the camera, m (a drawn rig's, as simulate --random-rig prints it)"/>
  <arg name="trail_length" default="15" doc="frames of motion trail drawn behind each marker in rviz (0: none)"/>
  <arg name="bag_delay" default="0.2" doc="rosbag play --delay: seconds it waits after advertising each topic (lets subscribers connect)"/>
  <arg name="bag_rate" default="1" doc="rosbag play --rate: the bag's speed (below 1 leaves a slow machine time, e.g. for the layout initialisation)"/>
  <arg name="standalone" default="false" doc="run each stage as its own process instead of nodelets in one manager"/>
  <arg name="respawn_delay" default="3" doc="seconds before a dead manager or stage is started again"/>
  <arg name="animate" default="false" doc="fit the ICT face's ARKit blendshape weights to the markers (topic blendshapes) and drive a face mesh (topic face_mesh)"/>
  <arg name="face" default="" doc="animate:= the face mesh the markers drive (OBJ, head frame, metres); empty: the ICT face"/>
  <arg name="target" default="" doc="animate:= a face mesh (OBJ, metres) to retarget the motion onto; empty: none"/>
  <arg name="target_landmarks" default="ict" doc="animate:= correspondences face -> target: 'ict' (two ICT-topology meshes) or a YAML file of point pairs"/>
  <arg name="face_distance" default="geodesic" doc="animate:= RBF distances on the face: geodesic (follows the lips' and lids' cuts) or euclidean"/>
  <arg name="extraction_machine" default="" doc="host (ROS machine address) of the camera: the simulated rig or video:= player and the extraction nodelet run there, in a nodelet manager of their own, so that only blobs, not images, cross the network; empty: this host"/>
  <arg name="extraction_env_loader" default="" doc="extraction_machine:= the env-loader on that host: a script that sets up the ROS environment with mirror_mocap and runs its arguments, e.g. the workspace's devel/env.sh (see docs/real_rig.md)"/>

  <arg name="rig_file" value="$(eval rig if rig != '' else find('mirror_mocap') + '/config/rig.yaml')" doc="(derived) the rig file the stages read"/>
  <arg name="builtin_layout" value="$(find mirror_mocap)/config/simulated_layout.yaml" doc="(derived) the built-in simulated face's layout"/>
  <arg name="simulated" value="$(eval camera == '' and bag == '' and video == '')" doc="(derived) true when no camera, bag or video is given: the simulated rig is the camera"/>
  <arg name="layout_file" value="$(eval layout if layout != '' else (builtin_layout if simulated else ''))" doc="(derived) the layout the stages read; empty: the tracking stage decides (the clip's own, the built-in one or initialised) and publishes it on layout"/>
  <arg name="initialise" value="$(eval layout_file == '')" doc="(derived) true when the tracking stage decides about the layout (and initialises one when there is none)"/>
  <arg name="layout_out_path" value="$(eval layout_out if layout_out != '' else (bag[:-4] + '.layout.yaml' if bag.endswith('.bag') else ''))" doc="(derived) the tracking stage's ~layout_out"/>
  <arg name="camera_ns" value="$(eval camera if camera != '' else 'camera')" doc="(derived) namespace the stages read image_raw and camera_info from"/>
  <arg name="remote_extraction" value="$(eval extraction_machine != '')" doc="(derived) true when extraction runs on extraction_machine"/>
  <arg name="extraction_manager" value="$(eval manager + '_camera' if extraction_machine != '' else manager)" doc="(derived) the manager the camera side is loaded into"/>
  <param name="use_sim_time" value="true" if="$(eval bag != '')"/>

  <!-- The camera side (the camera's driver and extraction) on the camera's host: a ROS machine
       started over ssh with its env-loader; the same machine name is this host when none is given. -->
  <machine if="$(arg remote_extraction)" name="camera_host" address="$(arg extraction_machine)"
           env-loader="$(arg extraction_env_loader)" default="never"/>
  <machine unless="$(arg remote_extraction)" name="camera_host" address="localhost" default="never"/>
  <node if="$(eval remote_extraction and not standalone)" machine="camera_host" pkg="nodelet" type="nodelet"
        name="$(arg extraction_manager)" args="manager" output="screen" respawn="true" respawn_delay="$(arg respawn_delay)">
    <param name="num_worker_threads" value="2"/>
  </node>

  <!-- Faults: a live capture should come back by itself, so the manager and every stage respawn.
       When the manager dies, each loader exits (its bond breaks) and is started again, and loads
       its nodelet into the manager started again. A stage that dies alone is started again into
       the running manager. Until then the stages downstream report "no input for N s" on
       /diagnostics (WARN, then ERROR), so a monitor sees the gap. (The players of bag:= and
       video:= stay required: their end is the end of the run.) -->
  <node pkg="nodelet" type="nodelet" name="$(arg manager)" args="manager" output="screen" unless="$(arg standalone)"
        respawn="true" respawn_delay="$(arg respawn_delay)">
    <param name="num_worker_threads" value="4"/>
  </node>

  <group if="$(arg simulated)">
    <node pkg="nodelet" type="nodelet" name="simulated_rig" output="screen" respawn="true" respawn_delay="$(arg respawn_delay)"
          machine="camera_host"
          args="$(eval ('standalone' if standalone else 'load') + ' mirror_mocap/SimulatedRigNodelet ' + ('' if standalone else extraction_manager))">
      <param name="rig_file" value="$(arg rig_file)"/>
      <param name="frames" value="$(arg sim_frames)"/>
      <param name="seed" value="$(arg sim_seed)"/>
      <param name="head_distance" value="$(arg sim_head_distance)" type="double"/>
    </node>
  </group>
  <node if="$(eval video != '')" pkg="mirror_mocap" type="play_frames" name="video_player" output="screen" required="true"
        machine="camera_host">
    <param name="input" value="$(arg video)"/>
    <param name="fps" value="$(arg fps)" type="double"/>
    <param name="rig_file" value="$(arg rig_file)"/>
    <param name="frame_id" value="$(arg camera_frame)"/>
    <param name="start_delay" value="$(arg video_delay)" type="double"/>
    <param name="wait_for_subscribers" value="$(arg video_wait_for_subscribers)" type="int"/>
  </node>
  <node if="$(eval bag != '')" pkg="rosbag" type="play" name="player" args="--clock --quiet --delay=$(arg bag_delay) --rate=$(arg bag_rate) $(arg bag)" required="true"/>

  <node pkg="nodelet" type="nodelet" name="extraction" output="screen" respawn="true" respawn_delay="$(arg respawn_delay)"
        machine="camera_host"
        args="$(eval ('standalone' if standalone else 'load') + ' mirror_mocap/ExtractionNodelet ' + ('' if standalone else extraction_manager))">
    <remap from="camera/image_raw" to="$(arg camera_ns)/image_raw"/>
    <remap from="camera/camera_info" to="$(arg camera_ns)/camera_info"/>
    <param name="rig_file" value="$(arg rig_file)"/>
    <param name="colours_file" value="$(arg colours)"/>
  </node>

  <node pkg="nodelet" type="nodelet" name="triangulation" output="screen" respawn="true" respawn_delay="$(arg respawn_delay)"
        args="$(eval ('standalone' if standalone else 'load') + ' mirror_mocap/TriangulationNodelet ' + ('' if standalone else manager))">
    <remap from="camera/camera_info" to="$(arg camera_ns)/camera_info"/>
    <param name="rig_file" value="$(arg rig_file)"/>
  </node>

  <node pkg="nodelet" type="nodelet" name="head_pose" output="screen" respawn="true" respawn_delay="$(arg respawn_delay)"
        args="$(eval ('standalone' if standalone else 'load') + ' mirror_mocap/HeadPoseNodelet ' + ('' if standalone else manager))">
    <param name="layout_file" value="$(arg layout_file)"/>
    <param if="$(arg initialise)" name="layout_topic" value="layout"/>
    <param name="camera_frame" value="$(arg camera_frame)"/>
    <param name="head_frame" value="$(arg head_frame)"/>
  </node>

  <node pkg="nodelet" type="nodelet" name="tracking" output="screen" respawn="true" respawn_delay="$(arg respawn_delay)"
        args="$(eval ('standalone' if standalone else 'load') + ' mirror_mocap/TrackingNodelet ' + ('' if standalone else manager))">
    <param name="layout_file" value="$(arg layout_file)"/>
    <param name="trail_length" value="$(arg trail_length)"/>
    <!-- No layout: the clip's own CLIP.layout.yaml beside the bag, the built-in one on the built-in
         rig, else initialised from the stream (an existing CLIP.layout.yaml is not replaced). -->
    <param if="$(arg initialise)" name="initialise" value="true"/>
    <param if="$(arg initialise)" name="clip" value="$(eval bag if bag != '' else video)"/>
    <param if="$(arg initialise)" name="builtin_rig" value="$(eval rig == '')"/>
    <param if="$(arg initialise)" name="builtin_layout" value="$(arg builtin_layout)"/>
    <param if="$(arg initialise)" name="layout_out" value="$(arg layout_out_path)"/>
    <param if="$(arg initialise)" name="layout_out_replace" value="$(eval layout_out != '')"/>
    <param if="$(arg initialise)" name="rig_file" value="$(arg rig_file)"/>
    <param if="$(arg initialise)" name="colours_file" value="$(arg colours)"/>
    <param if="$(arg initialise)" name="head_frame" value="$(arg head_frame)"/>
  </node>

  <node if="$(arg animate)" pkg="nodelet" type="nodelet" name="face_animation" output="screen"
        args="$(eval ('standalone' if standalone else 'load') + ' mirror_mocap/FaceAnimationNodelet ' + ('' if standalone else manager))">
    <param name="layout_file" value="$(arg layout_file)"/>
    <param if="$(arg initialise)" name="layout_topic" value="layout"/>
    <param name="head_frame" value="$(arg head_frame)"/>
    <param name="face" value="$(arg face)"/>
    <param name="target" value="$(arg target)"/>
    <param name="target_landmarks" value="$(arg target_landmarks)"/>
    <param name="face_distance" value="$(arg face_distance)"/>
  </node>

  <!-- rviz and users want a z-up world: the camera optical frame (z forward, y down) one metre up. -->
  <node pkg="tf2_ros" type="static_transform_publisher" name="world_to_camera"
        args="0 0 1.0 -1.5708 0 -1.5708 world $(arg camera_frame)"/>
  <node pkg="mirror_mocap" type="rig_visualization" name="rig_visualization">
    <param name="rig_file" value="$(arg rig_file)"/>
  </node>
  <node if="$(arg rviz)" pkg="rviz" type="rviz" name="rviz" args="-d $(find mirror_mocap)/rviz/mirror_mocap.rviz"/>
</launch>
