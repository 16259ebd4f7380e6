# All 3D candidates of one frame.
std_msgs/Header header   # stamp of the source image; frame_id: camera optical frame or head frame
uint32 frame
Candidate[] candidates
Ray[] rays               # the blobs that no candidate uses, as rays (in blob order)
