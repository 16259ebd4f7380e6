# Blendshape weights of a face model (ARKit-named shapes, e.g. the ICT face's browDown_L ..
# noseSneer_R), 0..1, stamped like the markers they were fitted to. "_L" / "Left" is the
# subject's left.
std_msgs/Header header
string[] names
float32[] weights
