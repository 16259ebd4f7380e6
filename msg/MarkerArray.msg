# Every marker of the layout, every frame.
std_msgs/Header header   # stamp of the source image; frame_id: the frame of the positions
uint32 frame
Marker[] markers
# Per-frame counts of the tracker (zero in ground truth).
uint32 num_tracked
uint32 num_estimated
uint32 num_lost
uint32 num_false_tracking   # markers whose nearest candidate failed the validity test JF
uint32 num_conflicts        # valid motions dropped because another marker used the same 2D blob
