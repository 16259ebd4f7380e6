<library path="lib/libmirror_mocap_nodelets">
  <class name="mirror_mocap/SimulatedRigNodelet" type="mirror_mocap::SimulatedRigNodelet" base_class_type="nodelet::Nodelet">
    <description>Ground-truth simulator of the camera, two mirrors and marked face: publishes images, camera_info, ground truth and tf.</description>
  </class>
  <class name="mirror_mocap/ExtractionNodelet" type="mirror_mocap::ExtractionNodelet" base_class_type="nodelet::Nodelet">
    <description>Camera image to 2D marker blobs per view (colour classes, partial connected components).</description>
  </class>
  <class name="mirror_mocap/TriangulationNodelet" type="mirror_mocap::TriangulationNodelet" base_class_type="nodelet::Nodelet">
    <description>2D blobs to 3D candidates through mirrored epipolar bands.</description>
  </class>
  <class name="mirror_mocap/HeadPoseNodelet" type="mirror_mocap::HeadPoseNodelet" base_class_type="nodelet::Nodelet">
    <description>Head pose from rigid head markers with adaptive Kalman filters; publishes tf2 and head-frame candidates.</description>
  </class>
  <class name="mirror_mocap/TrackingNodelet" type="mirror_mocap::TrackingNodelet" base_class_type="nodelet::Nodelet">
    <description>Per-marker Kalman tracking with false-tracking detection, conflict resolution and gap filling.</description>
  </class>
  <class name="mirror_mocap/FaceAnimationNodelet" type="mirror_mocap::FaceAnimationNodelet" base_class_type="nodelet::Nodelet">
    <description>Tracked markers to the ICT face's ARKit-named blendshape weights (bounded least squares).</description>
  </class>
</library>
