# One 2D marker blob found in the camera image.
uint8 VIEW_FRONTAL=0
uint8 VIEW_LEFT_MIRROR=1
uint8 VIEW_RIGHT_MIRROR=2

float64 x              # sub-pixel centroid, image column (pixels, distorted image coordinates)
float64 y              # sub-pixel centroid, image row (pixels)
float32 area           # pixels
float32 intensity      # mean brightness of the blob's pixels, 0..1
uint8 colour_class     # index into the colour classes of colours.yaml
uint8 view             # VIEW_* : which part of the image (frontal or a mirror) it lies in
int32 marker_id        # ground truth only: the marker that made it; -1 when unknown
