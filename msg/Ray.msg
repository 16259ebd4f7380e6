# The ray of a 2D blob that no 3D candidate of its frame uses: the marker that made the blob lies
# on it. A mirror blob's ray is reflected off its mirror and starts at the virtual camera centre.
geometry_msgs/Point origin       # metres, in the Candidates header's frame
geometry_msgs/Vector3 direction  # unit
uint8 colour_class
uint8 view                       # Blob2D.VIEW_* : the view the blob lies in
int32 blob                       # index into the source Blobs.blobs
