# All 2D marker blobs of one camera image.
std_msgs/Header header   # stamp and frame_id of the source image
uint32 frame             # frame number since the start of the stream
uint32 image_width       # pixels
uint32 image_height      # pixels
Blob2D[] blobs
