// Ground-truth simulator of the Mirror MoCap rig: a real face mesh carrying N facial markers and 7
// rigid head markers, moved by head motion and facial motion, seen by the rig's camera directly
// and in both mirrors. ROS-free (uses core geometry; core never uses sim).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "mirror_mocap/core/colour_classes.h"
#include "mirror_mocap/core/marker_layout.h"
#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/core/types.h"
#include "mirror_mocap/sim/hidden_head_marker.h"

namespace mirror_mocap {
namespace sim {

// The rendered colour (linear 0..1 RGB) of each marker colour class: pink, cyan-green, dark blue,
// purple, as fluorescent markers look under UV lamps.
constexpr int kNumColourClasses = 4;
extern const std::array<std::array<double, 3>, kNumColourClasses> kClassRgb;
// Most colour classes the simulator paints (SimOptions::num_colour_classes).
constexpr int kMaxColourClasses = 64;

// The rendered colour (linear 0..1 RGB) of class `colour_class` of a rig painted with
// `num_colour_classes` colours: up to 4, the pigments of kClassRgb; more, as many hues evenly
// spaced around the colour wheel at one saturation (a denser layout needs more classes to keep
// the same-colour markers as far apart as on the default one). Throws std::invalid_argument
// outside 1..kMaxColourClasses or for a class index >= num_colour_classes.
std::array<double, 3> classRgb(int colour_class, int num_colour_classes);
// The classifier's colour classes for such a rig, as the simulator renders them: per class its
// marker's 8-bit colour at the dimmest and brightest marker brightness, directly and through a
// mirror, and blended over the skin at 60, 35 and 20 % (rim pixels), as config/colours.yaml
// holds them for the 4 pigments, at a SimOptions::marker_gain. Names "c0", "c1", ...
std::vector<core::ColourClass> renderedColourClasses(int num_colour_classes, double marker_gain = 1.0);

struct SimOptions {
  int num_markers = 300;                       // facial markers, 50..3000
  int num_colour_classes = kNumColourClasses;  // 1..kMaxColourClasses (see classRgb)
  int num_head_markers = 7;                    // rigid head markers (ears, nose column, forehead edges)
  std::uint32_t seed = 1;                      // everything random (layout, brightness, noise) follows from it
  double noise_sigma = 2.0;                    // Gaussian pixel noise, 8-bit grey levels
  bool interlaced = false;                     // odd rows one field period later (moving markers comb)
  std::string motion_file;                     // AnimFace-format CSV of real facial motion; empty: built-in expressions
  std::string expression = "talking";          // built-in: talking, jaw_open, smile, pucker, brow_raise, cheek_puff, all, neutral
  double head_rotation_deg = 25.0;             // amplitude of smooth head rotation about each axis
  double head_translation_m = 0.03;            // amplitude of head translation along each axis
  double marker_diameter_m = 0.0035;
  double neutral_seconds = 0.0;  // a still neutral face for this long at the start
  double motion_start_s = 0.0;   // where in the motion file the clip starts (seconds)
  // The paper's initialisation sequence (Sect. 3.2) for this long at the start: a neutral face whose
  // head moves slowly right-up, right-down, left-up and left-down (each out and back to the
  // neutral pose), then the head motion and facial motion as without it.
  double neutral_start_s = 0.0;
  // >= 0: the head markers wear this colour class and no facial marker does (a class of their own).
  int head_colour = -1;
  double face_scale = 1.0;  // scale of the canonical face mesh (1: its adult size)
  bool occlusion = true;    // depth test against the face (false: only facing and mirror extent)

  // Realism, chosen against the physically rendered clip (docs/simulator.md, "Realism options");
  // the defaults keep the original look.
  // Sampling noise of lit surfaces (a path tracer's, or a sensor's at low light): relative sigma of
  // the skin's radiance per pixel and channel (RenderedVsSimulated compares it with the Cycles
  // render); the emissive markers and the black surroundings keep only noise_sigma.
  double skin_noise = 0.0;
  // Width (pixels) of the ramp over which a marker disc's edge fades: optics, pixel filter and
  // sensor blur (the render's Blackman-Harris pixel filter widens blobs more than its own width).
  double marker_edge_px = 1.5;
  double marker_gain = 1.0;  // scales every marker's emitted brightness (the render saturates its markers)
  // Depth test per marker pixel against the face, with the marker a half-sunk emissive sphere
  // (as in the render): where the skin tilts away from the view, most at the silhouette, the skin
  // in front hides part of the sphere and the blob's centroid moves off the projected centre.
  // false: a visible marker is drawn whole.
  bool partial_occlusion = false;
  // Recording effects of a camcorder, applied after the noise in this order:
  // chroma subsampling of its YCbCr recording: "none", "4:2:0" (chroma at half resolution both
  // ways, DV PAL / MPEG) or "4:1:1" (quarter horizontal resolution, DV NTSC);
  std::string chroma_subsampling = "none";
  // then an intra-frame (MJPEG / DV-like) JPEG compression of this quality 1..100; 0: none.
  int jpeg_quality = 0;

  // The face: "mediapipe" (the canonical face moved by the built-in expressions or motion_file)
  // or "ict" (the ICT blendshape face, sim/ict_face.h, moved by known ARKit-named weights with
  // its own layout and head markers; motion_file and expression do not apply).
  std::string face = "mediapipe";
  // Weight curves of the ICT face: "random" (smooth bumps, a few shapes at a time, from seed),
  // "visemes" (a-i-u-e-o keyframes over jaw and lips) or a Live Link Face CSV file
  // (core/blendshape_export.h; its head angles are not used).
  std::string blendshape_curves = "random";
  // Another person's face: < 0 the generic face; otherwise the ICT face model's identity weights
  // drawn from N(0, 1) with it. The ICT face takes them directly; the MediaPipe face takes the same
  // identity's offsets carried over from the ICT face (applyIctIdentity), so both vary.
  long identity_seed = -1;

  // Where the neutral head centre sits: this far in front of the camera (z), 1 cm above the axis.
  double head_distance_m = 0.55;
  // Speed of the simulated head motion (1: the default sinusoids; 2: twice as fast, half the
  // period). The rigid motion recorded in a motion file keeps its own speed.
  double head_speed = 1.0;
  // Exposure as a fraction of the frame period, 0..1: each frame averages renders over the exposure,
  // centred on the frame's stamp (0: an instantaneous exposure, no motion blur).
  double shutter = 0.0;
  // Scales the facial motion (1: as today): built-in expressions' displacements and jaw angle, a
  // motion file's displacements from its first sample, the ICT face's weights (kept within 0..1).
  double expression_scale = 1.0;
  // Head markers seen only in some views for a span of frames, each with a same-colour decoy
  // appended to the layout as a facial marker (sim/hidden_head_marker.h).
  std::vector<HiddenHeadMarker> hidden_head_markers;
};

// Sub-frame renders a frame's exposure of `shutter` (a fraction of the frame period) averages.
int shutterSamples(double shutter);

// Everything true about one frame.
struct FrameTruth {
  std::uint32_t frame = 0;
  double stamp = 0.0;                                                // seconds from the clip start
  Eigen::Isometry3d head_pose = Eigen::Isometry3d::Identity();       // camera <- head: p_cam = R p_head + t
  std::vector<Eigen::Vector3d> positions;                            // per layout marker, camera frame, metres
  std::vector<std::array<bool, core::kNumViews>> visible;            // indexed by core::View
  std::vector<std::array<Eigen::Vector2d, core::kNumViews>> pixels;  // true centroid per view (distorted image)
  std::vector<Eigen::Vector3d> mesh_vertices;                        // the deformed face mesh, camera frame (for rendering)
  // The ICT face's expression weights (Simulator::blendshapeNames() order); empty otherwise.
  std::vector<double> blendshape_weights;

  // Number of markers visible in the frontal view and in at least one mirror.
  int numVisibleFrontalAndMirror() const;
};

class Simulator {
 public:
  // Throws std::invalid_argument on options out of range.
  Simulator(const core::RigConfig& rig, const SimOptions& options);
  ~Simulator();
  Simulator(Simulator&&) noexcept;
  Simulator& operator=(Simulator&&) noexcept;

  const core::RigConfig& rig() const;
  const SimOptions& options() const;
  // Marker ids, names, colours, head flags and neutral positions in the head frame.
  const core::MarkerLayout& layout() const;
  // The head pose at the reference (neutral) instant: layout positions map to the camera with it.
  Eigen::Isometry3d neutralHeadPose() const;
  // Number of frames the motion source provides (built-in expressions: unbounded, returns 0).
  std::uint32_t motionFrames() const;

  FrameTruth truth(std::uint32_t frame) const;
  // The truth of a frame's facial motion seen with a given head pose (camera <- head) instead
  // of the simulated head motion, e.g. neutralHeadPose() * a 25 deg turn.
  FrameTruth truthWithHeadPose(std::uint32_t frame, const Eigen::Isometry3d& head_pose) const;
  // The face mesh (neutral, head frame) the markers sit on.
  const std::vector<Eigen::Vector3d>& neutralMeshVertices() const;
  const std::vector<std::array<int, 3>>& meshTriangles() const;
  // The ICT face's expression names (empty for the MediaPipe face).
  const std::vector<std::string>& blendshapeNames() const;
  // Renders the camera image (CV_8UC3, BGR) of a frame's truth.
  void render(const FrameTruth& truth, cv::Mat& bgr) const;
  // Ground-truth blobs (one per visible marker per view, marker_id set).
  core::BlobFrame truthBlobs(const FrameTruth& truth) const;
  // Ground-truth markers (camera frame): every layout marker, status Tracked, quality 1, views =
  // bit mask of the views it is visible in.
  core::MarkerFrame truthMarkers(const FrameTruth& truth) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace sim
}  // namespace mirror_mocap
