// Initialisation of a marker layout from a person's own footage (Lin & Ouhyoung 2005, Sect. 3.2 b
// and Sect. 5.1 step 1), ROS-free; `init_layout`, `process` and the tracking nodelet run this code.
//
// AutoInitSequence: the sequencing of AutoInitialiser once the head markers are known: head-frame
// candidates of neutral frames go in; after `frames` of them the layout comes out, or the error,
// and a failed attempt starts over with the next frame (the live graph keeps trying).
//
// LayoutInitialiser: from camera-frame candidates when no head marker is known yet.
//   A. The face is rigid while it is neutral: each frame's rigid motion relative to the first
//      frame is fitted to the first frame's candidates (predicted from the last two frames, nearest
//      same-colour candidate, trimmed Arun fits), the candidates are taken back into the first
//      frame's coordinates and clustered by AutoInitialiser: every marker's first-frame position.
//   B. Head markers, by one of:
//      - colour: the markers of a colour class of their own;
//      - pixels: the markers nearest to given frontal-view pixels of the first frame;
//      - automatically: over the frames after the neutral ones (the face moves), each marker is
//        followed along the dominant rigid motion; the head markers are the largest well-spread
//        set of >= min_head_markers whose mutual distances stay within rigidity_tolerance of the
//        neutral ones (a maximum clique).
//   C. AutoInitSequence with those head markers over the neutral frames (head pose from the head
//      markers, as tracking will see it), then the checks: enough head markers, not collinear, and a
//      face that did not move during the neutral frames.
// Every failure is an InitialisationError whose message says what to do.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <cstdint>
#include <functional>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "mirror_mocap/core/auto_init.h"
#include "mirror_mocap/core/extraction.h"
#include "mirror_mocap/core/head_pose.h"
#include "mirror_mocap/core/init_attempts.h"
#include "mirror_mocap/core/marker_layout.h"
#include "mirror_mocap/core/pipeline.h"
#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/core/triangulation.h"
#include "mirror_mocap/core/types.h"

namespace mirror_mocap {
namespace core {

// Bad footage or designation: the message says what was wrong and what to do.
class InitialisationError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

class AutoInitSequence {
 public:
  using Step = InitStep;
  AutoInitSequence(const AutoInitParams& params, const MarkerLayout& head_layout);
  // Head-frame candidates of one frame. Done: layout() holds the layout; Failed: error() says why,
  // and the next frame starts a new attempt.
  Step addFrame(const CandidateFrame& head_frame);
  const MarkerLayout& layout() const { return layout_; }
  const AutoInitStats& stats() const { return stats_; }
  const std::string& error() const { return attempts_.error(); }
  std::size_t frames() const { return attempts_.frames(); }
  std::size_t framesNeeded() const { return static_cast<std::size_t>(params_.frames); }
  std::size_t attempts() const { return attempts_.attempts(); }

 private:
  AutoInitParams params_;
  MarkerLayout head_layout_;
  InitAttempts<AutoInitialiser> attempts_;
  MarkerLayout layout_;
  AutoInitStats stats_;
};

enum class HeadMarkerSource { Layout, Colour, Pixels, Automatic };

struct LayoutInitOptions {
  AutoInitParams auto_init;  // auto_init.frames: the neutral frames
  HeadMarkerSource head_source = HeadMarkerSource::Automatic;
  MarkerLayout head_layout;                  // Layout: the given head markers (head frame)
  int head_colour = -1;                      // Colour: the class of the head markers
  std::vector<Eigen::Vector2d> head_pixels;  // Pixels: frontal view of the first frame
  double pixel_tolerance = 6.0;              // px: a designated pixel to its marker's frontal image
  int rigidity_frames = 90;                  // Automatic: frames after the neutral ones watched
  double rigidity_tolerance = 0.0005;        // m: |d_ij - d_ij(neutral)| of head markers (at rigidity_percentile)
  double rigidity_percentile = 0.9;          // of the watched frames' smoothed |d_ij - d_ij(neutral)|
  int rigidity_smoothing = 5;                // frames: d_ij - d_ij(neutral) as the median of this many
  double rigidity_min_seen = 0.6;            // fraction of the watched frames a head marker must be followed in
  int min_head_markers = 4;
  double min_head_spread = 0.008;  // m: RMS extent of the head markers across their main axis
  // The neutral check: the share of frontal blobs (with a mirror partner) that no found marker
  // explains, averaged over the neutral frames; more means the face moved.
  double max_unexplained = 0.12;
  bool accept_motion = false;  // warn instead of failing the neutral check
  double motion_gate = 0.004;  // m: a frame's candidate to its predicted marker (step A, B)
  HeadPoseParams head_pose;
};

void validateLayoutInitOptions(const LayoutInitOptions& options);

// A colours file's optional top-level `head_colour: K`: the class worn only by the rigid head
// markers; -1 when it has none. Throws std::runtime_error naming the file (as loadColourClasses),
// and when K is not one of its classes.
int loadHeadColour(const std::string& path);

struct InitMarkerViews {
  std::uint32_t id = 0;
  int frames = 0;                     // neutral frames it was found in
  int left = 0, right = 0, both = 0;  // of those, seen in the left, the right, both mirrors
  bool suspected_ghost = false;       // shares its frontal blob with another marker in most of its frames
};

struct LayoutInitReport {
  std::size_t frames = 0;             // frames given
  std::size_t neutral_frames = 0;     // used for the layout
  std::size_t watched_frames = 0;     // watched for rigidity (automatic head markers)
  std::size_t first_frame_blobs = 0;  // frontal blobs of the first frame
  std::size_t markers = 0, head_markers = 0;
  std::vector<std::uint32_t> head_ids;
  // m: the largest change of a distance between two head markers: automatically, its smoothed
  // change at rigidity_percentile over the watched frames; otherwise its 90th percentile over the
  // neutral frames (head frame)
  double head_rigidity = 0.0;
  double head_spread = 0.0;  // m: RMS extent across their main axis
  double unexplained = 0.0;  // the neutral check's share
  std::size_t suspected_ghosts = 0;
  std::vector<InitMarkerViews> views;
  AutoInitStats stats;
  std::vector<std::string> warnings;
  // Step A's layout of all markers (first-frame camera coordinates) and each neutral frame's rigid
  // motion from the first frame (camera_k <- camera_0); empty with given head markers.
  MarkerLayout first_frame_markers;
  std::vector<Eigen::Isometry3d> neutral_motion;
  Eigen::Isometry3d camera_from_head = Eigen::Isometry3d::Identity();  // at the first frame
};

class LayoutInitialiser {
 public:
  // Throws std::invalid_argument for bad options.
  LayoutInitialiser(const RigConfig& rig, const LayoutInitOptions& options);
  // With the pipeline's extraction and triangulation (config.layout is not used), for addImage.
  LayoutInitialiser(const PipelineConfig& config, const LayoutInitOptions& options);
  // One frame's blobs and camera-frame candidates (their blob indices refer to `blobs`).
  void addFrame(const BlobFrame& blobs, const CandidateFrame& candidates);
  // One image, through extraction and triangulation (needs the PipelineConfig constructor).
  void addImage(const cv::Mat& image, PixelFormat format, double stamp, std::uint32_t frame);
  const BlobFrame& firstBlobs() const { return frames_.front().blobs; }
  const CandidateFrame& firstCandidates() const { return frames_.front().candidates; }
  // Every marker's first-frame position known already (from a scan, core/scan_registration.h):
  // step A and the neutral frames are not needed; the head markers are chosen among these, and the
  // layout is these markers in the head frame. Head markers found automatically still need the
  // frames after the first in which the face moves.
  void setFirstFrameMarkers(const MarkerLayout& markers) { first_frame_markers_ = markers; }
  std::size_t frames() const { return frames_.size(); }
  // Frames run() would use (neutral + watched); more are not kept.
  std::size_t framesWanted() const;
  bool ready() const { return frames_.size() >= framesWanted(); }
  // The layout (head markers first, ids 0.., then facial markers). Throws InitialisationError.
  MarkerLayout run(LayoutInitReport* report = nullptr) const;

 private:
  struct Frame {
    BlobFrame blobs;
    CandidateFrame candidates;
  };
  // Step B, automatically: indices into `all` (step A's markers, first-frame coordinates).
  // Frames from `start` on are watched; `before` and `last` are the rigid motions of the two frames
  // before it (camera_k <- first frame).
  std::vector<int> automaticHeadMarkers(const MarkerLayout& all, std::size_t start, const Eigen::Isometry3d& before,
                                        const Eigen::Isometry3d& last, LayoutInitReport& report) const;

  RigConfig rig_;
  LayoutInitOptions options_;
  std::vector<Frame> frames_;
  std::unique_ptr<MarkerExtractor> extractor_;
  std::unique_ptr<CandidateTriangulator> triangulator_;
  MarkerLayout first_frame_markers_;
};

// The live graph's sequencing of LayoutInitialiser (the tracking nodelet without a layout): frames
// go in until it has what it needs (neutral frames, then the frames watched for head markers found
// automatically); then the layout comes out, or the error, and a failed attempt starts over with
// the next frame.
class LayoutInitSequence {
 public:
  using Step = InitStep;
  // Throws std::invalid_argument for bad options.
  LayoutInitSequence(const RigConfig& rig, const LayoutInitOptions& options);
  // One frame's blobs and camera-frame candidates (their blob indices refer to `blobs`).
  Step addFrame(const BlobFrame& blobs, const CandidateFrame& candidates);
  // Done: the layout (head frame: the camera's axes at firstStamp(), origin at the head markers'
  // centroid) and its report.
  const MarkerLayout& layout() const { return layout_; }
  const LayoutInitReport& report() const { return report_; }
  double firstStamp() const { return first_stamp_; }
  // Failed: why, and what to do.
  const std::string& error() const { return attempts_.error(); }
  // What the attempt under way waits for, e.g. "neutral frames: 12 of 60".
  std::string progress() const;
  std::size_t frames() const { return attempts_.frames(); }
  std::size_t framesNeeded() const;
  std::size_t attempts() const { return attempts_.attempts(); }

 private:
  RigConfig rig_;
  LayoutInitOptions options_;
  InitAttempts<LayoutInitialiser> attempts_;
  MarkerLayout layout_;
  LayoutInitReport report_;
  double first_stamp_ = 0.0;
};

// The head markers by the colours file's head_colour (loadHeadColour) when it has one: sets
// options.head_source and head_colour and returns true; otherwise leaves options as they are.
bool useHeadColourOf(const std::string& colours_path, LayoutInitOptions& options);

// The rigid motion of a frame's candidates relative to reference points (nearest same-colour
// candidate to predicted * reference within gate, trimmed Arun fits at shrinking gates).
// Returns false (and leaves pose) with fewer than 4 pairs.
bool fitRigidMotion(const std::vector<Eigen::Vector3d>& reference, const std::vector<std::uint8_t>& colours,
                    const CandidateFrame& frame, double gate, Eigen::Isometry3d& pose, std::vector<int>* match = nullptr);

// The largest set of nodes that are pairwise joined (adjacency: symmetric), among the maximal
// cliques that pass `accept` (Bron-Kerbosch with pivoting, at most max_calls recursions).
std::vector<int> largestClique(const std::vector<std::vector<bool>>& adjacency,
                               const std::function<bool(const std::vector<int>&)>& accept, long max_calls = 2000000);

// RMS extent of points across their main axis (0 for collinear points), metres.
double spreadAcrossMainAxis(const std::vector<Eigen::Vector3d>& points);

}  // namespace core
}  // namespace mirror_mocap
