# A potential 3D marker position: a frontal blob paired with same-colour mirror blob(s)
# inside its mirrored epipolar band.
uint8 MIRROR_LEFT=1
uint8 MIRROR_RIGHT=2
uint8 MIRROR_BOTH=3

geometry_msgs/Point position   # metres, in the header's frame
uint8 colour_class
uint8 mirrors                  # MIRROR_* : the mirror view(s) that were paired with the frontal blob
int32 frontal_blob             # index into the source Blobs.blobs
int32 left_blob                # index into Blobs.blobs, -1 when the left mirror is not used
int32 right_blob               # index into Blobs.blobs, -1 when the right mirror is not used
float32 residual               # metres: RMS distance of the triangulated point from its rays
