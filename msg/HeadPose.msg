# The head pose of one frame, camera <- head (p_camera = R p_head + t), as the head pose stage
# found it. Published every frame, also while the head is lost.
std_msgs/Header header     # stamp of the source image; frame_id: the camera frame (the pose's parent)
uint32 frame
string child_frame_id      # the head frame

uint8 TRACKING = 0         # fitted to the head markers this frame
uint8 PREDICTED = 1        # no accepted fit this frame: the filter's prediction
uint8 LOST = 2             # unknown: the pose is NaN and must not be used
uint8 status

geometry_msgs/Pose pose    # metres, unit quaternion; NaN while LOST
uint32[] head_marker_ids   # layout ids of the head markers the fit used (empty unless TRACKING)
uint32 num_head_markers    # head markers in the layout
float64 residual           # m: RMS distance of the used head markers from the fitted pose; NaN without a fit
bool fit_rejected          # a fit was found but not accepted (the pose is then predicted or lost)
string rejection           # why there is no accepted fit ("none" when TRACKING)
float64 facial_support     # share (0..1) of the facial markers with a candidate where the pose puts them; NaN when not checked
