<!-- Records a camera's image and camera_info (and tf) to a bag for later processing:
       roslaunch mirror_mocap record.launch camera:=/my_camera bag:=/data/session1.bag
     then   rosrun mirror_mocap process /data/session1.bag (with its image-topic option: /my_camera/image_raw)
     or     roslaunch mirror_mocap track.launch bag:=/data/session1.bag camera:=/my_camera -->
<launch>
  <arg name="camera" default="/camera" doc="namespace of the camera (image_raw + camera_info)"/>
  <arg name="bag" default="$(env HOME)/mirror_mocap_clip.bag" doc="output bag file"/>
  <arg name="split_size_mb" default="0" doc="split the recording into files of this many MB (0: one file)"/>
  <node pkg="rosbag" type="record" name="recorder" output="screen"
        args="-O $(arg bag) $(eval '' if int(split_size_mb) == 0 else '--split --size=' + str(split_size_mb)) $(arg camera)/image_raw $(arg camera)/camera_info /tf /tf_static"/>
</launch>
