// Plain data exchanged between the pipeline stages (ROS-free mirrors of the msg/ definitions).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

namespace mirror_mocap {
namespace core {

// Where in the image a blob lies. Values equal Blob2D.msg's VIEW_* constants.
enum class View : std::uint8_t { Frontal = 0, LeftMirror = 1, RightMirror = 2 };
constexpr int kNumViews = 3;

inline const char* viewName(View v) {
  switch (v) {
    case View::Frontal: return "frontal";
    case View::LeftMirror: return "left";
    case View::RightMirror: return "right";
  }
  return "unknown";
}

// A 2D marker blob (pixel coordinates of the distorted image).
struct Blob {
  double x = 0.0;          // column, pixels
  double y = 0.0;          // row, pixels
  float area = 0.0f;       // pixels
  float intensity = 0.0f;  // mean brightness 0..1
  std::uint8_t colour_class = 0;
  View view = View::Frontal;
  std::int32_t marker_id = -1;  // ground truth only
};

struct BlobFrame {
  double stamp = 0.0;  // seconds
  std::uint32_t frame = 0;
  int image_width = 0;
  int image_height = 0;
  std::vector<Blob> blobs;
};

// Candidate.msg's MIRROR_* bits.
constexpr std::uint8_t kMirrorLeftBit = 1;
constexpr std::uint8_t kMirrorRightBit = 2;

// A potential 3D marker position from a frontal blob and mirror blob(s).
struct Candidate {
  Eigen::Vector3d position = Eigen::Vector3d::Zero();  // metres
  std::uint8_t colour_class = 0;
  std::uint8_t mirrors = 0;  // kMirror*Bit
  std::int32_t frontal_blob = -1;
  std::int32_t left_blob = -1;
  std::int32_t right_blob = -1;
  double residual = 0.0;  // metres
};

// The ray of a blob that no candidate of its frame uses (a marker seen in one view only, or in
// both mirrors but not frontally): the marker lies on it. A mirror blob's ray is reflected off its
// mirror and starts at the virtual camera centre.
struct BlobRay {
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();      // metres
  Eigen::Vector3d direction = Eigen::Vector3d::UnitZ();  // unit
  std::uint8_t colour_class = 0;
  View view = View::Frontal;
  std::int32_t blob = -1;  // index into the source BlobFrame::blobs
};

struct CandidateFrame {
  double stamp = 0.0;
  std::uint32_t frame = 0;
  std::vector<Candidate> candidates;
  std::vector<BlobRay> rays;  // the blobs no candidate uses, in blob order
};

// Values equal Marker.msg's status constants.
enum class MarkerStatus : std::uint8_t { Tracked = 0, Estimated = 1, Lost = 2 };

// Marker.msg's views bits.
constexpr std::uint8_t viewBit(View v) { return static_cast<std::uint8_t>(1u << static_cast<unsigned>(v)); }

struct MarkerState {
  std::uint32_t id = 0;
  std::string name;
  std::uint8_t colour_class = 0;
  bool head_marker = false;
  Eigen::Vector3d position = Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
  MarkerStatus status = MarkerStatus::Lost;
  float quality = 0.0f;
  std::uint8_t views = 0;
  std::int32_t candidate = -1;
};

struct MarkerFrame {
  double stamp = 0.0;
  std::uint32_t frame = 0;
  std::vector<MarkerState> markers;
  std::uint32_t num_tracked = 0;
  std::uint32_t num_estimated = 0;
  std::uint32_t num_lost = 0;
  std::uint32_t num_false_tracking = 0;
  std::uint32_t num_conflicts = 0;
};

}  // namespace core
}  // namespace mirror_mocap
