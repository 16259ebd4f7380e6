// Accuracy figures of a tracking result against ground truth (the simulator's), as the paper
// reports them (Sect. 6: false tracking and conflicts per frame, Figs. 13-14) plus 3D errors.
//
// Inputs per frame:
//   truth   every marker's position in the CAMERA frame and the true head pose camera <- head
//   result  the pipeline's markers (normally in the HEAD frame, with status) and, when it has one,
//           the estimated head pose camera <- head
// Frames are paired by stamp: equal stamps, or the nearest truth stamp within half a truth frame.
// Markers are paired by id.
//
// 3D errors are measured two ways for every TRACKED and every ESTIMATED marker:
//   head frame   the result position (estimated head frame) against the truth mapped into the
//                TRUE head frame: the error of the facial motion a user animates with, which
//                includes the head pose error
//   camera frame the result mapped to the camera through the ESTIMATED head pose against the
//                truth: the error of the reconstruction in space (needs the estimated pose)
//
// Identity swap: a marker whose output lies closer to another marker's true position than to its
// own (head frame) for more than `swap_min_frames - 1` consecutive frames. Each such run of one
// marker counts once, so two markers exchanging identities count as two. A swap is "while TRACKED"
// when the marker was TRACKED in any frame of it.
//
// Everything is SI (metres, radians, seconds); summaryTable() prints mm and degrees for people.
#pragma once

#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include <array>
#include <utility>
#include <cstdint>
#include <string>
#include <vector>

#include "mirror_mocap/core/types.h"

namespace mirror_mocap {
namespace core {
namespace evaluation {

struct TruthFrame {
  MarkerFrame markers;  // camera frame
  Eigen::Isometry3d camera_from_head = Eigen::Isometry3d::Identity();
};

struct ResultFrame {
  MarkerFrame markers;
  bool markers_in_head_frame = true;  // false: markers are in the camera frame
  bool has_head_pose = false;
  Eigen::Isometry3d camera_from_head = Eigen::Isometry3d::Identity();
};

struct Options {
  int swap_min_frames = 4;        // "more than 3 consecutive frames"
  double stamp_tolerance = -1.0;  // seconds; < 0: half the median spacing of the truth stamps
};

struct ErrorStats {
  std::size_t count = 0;
  double mean = 0.0;
  double rms = 0.0;
  double p95 = 0.0;  // linear interpolation between order statistics
  double p99 = 0.0;  // likewise
  double max = 0.0;
};
ErrorStats computeStats(std::vector<double> values);

struct SwapEvent {
  std::uint32_t marker_id = 0;
  std::uint32_t other_id = 0;  // the marker whose truth it sat closest to (most often in the run)
  std::uint32_t first_frame = 0;
  std::uint32_t last_frame = 0;
  int length = 0;          // frames
  int tracked_frames = 0;  // of them, frames in which the marker was TRACKED (not ESTIMATED)
};

struct FrameFigures {
  double stamp = 0.0;
  std::uint32_t frame = 0;
  bool matched = false;  // a result frame was paired with this truth frame
  int num_markers = 0;   // in the truth
  int num_tracked = 0;
  int num_estimated = 0;
  int num_lost = 0;            // LOST or absent from the result
  int num_false_tracking = 0;  // the tracker's own counts
  int num_conflicts = 0;
  int num_swapped = 0;       // markers in a swap run (of the required length) this frame
  double tracked_rms = 0.0;  // head frame, metres; NaN when none
  double estimated_rms = 0.0;
  double tracked_max = 0.0;
  bool has_head_pose = false;
  double rotation_error = 0.0;     // radians
  double translation_error = 0.0;  // metres
};

struct Report {
  std::size_t truth_frames = 0;
  std::size_t result_frames = 0;
  std::size_t matched_frames = 0;
  std::size_t unmatched_result_frames = 0;  // no truth frame near their stamp
  std::size_t markers = 0;                  // distinct ids in the truth
  double stamp_tolerance = 0.0;

  ErrorStats tracked_head;  // metres
  ErrorStats estimated_head;
  ErrorStats tracked_camera;
  ErrorStats estimated_camera;

  std::size_t head_pose_frames = 0;  // matched frames with an estimated pose
  ErrorStats rotation;               // radians
  ErrorStats translation;            // metres

  // Means over matched frames of (count / markers in the frame), like the paper's percentages.
  double false_tracking_rate = 0.0;
  double conflict_rate = 0.0;
  double output_fraction = 0.0;      // (TRACKED + ESTIMATED) / markers
  double min_output_fraction = 0.0;  // the worst frame
  double tracked_fraction = 0.0;
  double estimated_fraction = 0.0;
  std::size_t lost_samples = 0;  // LOST or absent, over matched frames
  int max_lost_in_frame = 0;

  std::size_t identity_swaps = 0;
  std::size_t swapped_markers = 0;  // distinct markers with at least one swap
  // Swaps with the marker TRACKED in at least one of their frames: a wrong candidate taken, not
  // only an estimate nearer a neighbour's truth.
  std::size_t tracked_identity_swaps = 0;
  std::vector<SwapEvent> swaps;

  std::vector<FrameFigures> frames;  // one per truth frame, in stamp order
};

// Throws std::invalid_argument when the truth is empty.
Report evaluate(const std::vector<TruthFrame>& truth, const std::vector<ResultFrame>& result, const Options& options = {});

// Rotation angle of R_a^T R_b (radians) and |t_a - t_b| (metres).
double rotationError(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b);
double translationError(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b);

// CPU time spent in one pipeline stage (the paper's Table 1), e.g. as the offline processing
// tool measures it.
struct StageTime {
  std::string stage;
  double seconds = 0.0;
};
// Reads CSV rows "stage,seconds" ('#' comments and a header line "stage,seconds" allowed); rows
// of the same stage add up, so a file may hold one row per stage per frame. Order of first
// appearance. Throws std::runtime_error naming the file and line.
std::vector<StageTime> readStageTimes(const std::string& path);

// Human-readable table (mm, degrees, %); with stage times, their share of the total too.
std::string summaryTable(const Report& report, const std::vector<StageTime>& stages = {});
// JSON document (SI units; key names carry the unit), per-frame series included when asked.
std::string toJson(const Report& report, bool include_frames = true, const std::vector<StageTime>& stages = {});
// PNG plots: error_over_time.png (tracked/estimated RMS per frame, mm), tracking_errors.png
// (false tracking, conflicts, lost and swapped markers per frame, like the paper's Fig. 13-14),
// head_pose_error.png (rotation deg, translation mm). Returns the paths written; throws
// std::runtime_error when the directory cannot be created or a file not written.
std::vector<std::string> writePlots(const Report& report, const std::string& directory);
// One line chart over time t (seconds; the axis starts at t's first value), as the plots above
// draw theirs: per series a name for the legend, a colour (blue, green, red 0..255) and one
// value per t (NaN: a gap). The y axis runs from 0 (or a round value below the lowest) to a
// round value above the highest. Throws std::runtime_error when the file cannot be written.
struct PlotSeries {
  std::string name;
  std::array<int, 3> bgr{{200, 90, 20}};
  std::vector<double> values;
};
void writeLineChart(const std::string& path, const std::string& title, const std::string& y_label, const std::vector<double>& t,
                    const std::vector<PlotSeries>& series);
// cpu_time.png: one bar per stage with its share of the total (like the paper's Table 1).
constexpr const char* kStageTimePlotName = "cpu_time.png";
std::string writeStageTimePlot(const std::vector<StageTime>& stages, const std::string& directory);
// The same plots as images (file name, BGR image), for a program that writes them itself;
// createPlotDirectory makes the folder (std::runtime_error naming it when it cannot), writePng
// encodes and writes one (core::WriteError naming the file and the reason).
std::vector<std::pair<std::string, cv::Mat>> plotImages(const Report& report);
cv::Mat stageTimePlotImage(const std::vector<StageTime>& stages);
void createPlotDirectory(const std::string& directory);
void writePng(const std::string& path, const cv::Mat& image);

}  // namespace evaluation
}  // namespace core
}  // namespace mirror_mocap
