# One tracked marker in one frame.
uint8 TRACKED=0      # measured this frame from a valid candidate
uint8 ESTIMATED=1    # not measured (missing, invalid or conflicting); estimated from neighbours
uint8 LOST=2         # no usable measurement nor estimate; position is NaN

uint32 id
string name
uint8 colour_class
bool head_marker               # true for the rigid head markers used for head pose
geometry_msgs/Point position   # metres, in the MarkerArray header's frame
uint8 status                   # TRACKED / ESTIMATED / LOST
float32 quality                # 0 (unreliable) .. 1 (best)
uint8 views                    # bit mask of views it was seen in: 1 frontal, 2 left mirror, 4 right mirror
int32 candidate                # index into the Candidates used, -1 when none
