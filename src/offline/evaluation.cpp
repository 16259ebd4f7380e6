#include "mirror_mocap/core/evaluation.h"

#include "mirror_mocap/core/output_files.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <numeric>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <stdexcept>
#include <unordered_map>

namespace mirror_mocap {
namespace core {
namespace evaluation {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

double median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::nth_element(v.begin(), v.begin() + static_cast<long>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

double rmsOf(const std::vector<double>& v) {
  if (v.empty()) return kNaN;
  double s = 0.0;
  for (double x : v) s += x * x;
  return std::sqrt(s / static_cast<double>(v.size()));
}

bool outputs(MarkerStatus s) { return s == MarkerStatus::Tracked || s == MarkerStatus::Estimated; }

// A marker's current run of frames closer to another marker's truth than to its own.
struct SwapRun {
  int start = -1;  // truth frame index
  int length = 0;
  int tracked = 0;  // frames of the run in which the marker was TRACKED
  std::map<std::uint32_t, int> others;
};

}  // namespace

ErrorStats computeStats(std::vector<double> values) {
  ErrorStats s;
  s.count = values.size();
  if (values.empty()) return s;
  std::sort(values.begin(), values.end());
  double sum = 0.0, sq = 0.0;
  for (double v : values) {
    sum += v;
    sq += v * v;
  }
  const double n = static_cast<double>(values.size());
  s.mean = sum / n;
  s.rms = std::sqrt(sq / n);
  s.max = values.back();
  const auto percentile = [&](double fraction) {
    const double pos = fraction * (n - 1.0);
    const std::size_t lo = static_cast<std::size_t>(std::floor(pos));
    const std::size_t hi = std::min(lo + 1, values.size() - 1);
    return values[lo] + (pos - static_cast<double>(lo)) * (values[hi] - values[lo]);
  };
  s.p95 = percentile(0.95);
  s.p99 = percentile(0.99);
  return s;
}

double rotationError(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  const Eigen::Matrix3d r = a.linear().transpose() * b.linear();
  // acos of the trace is ill-conditioned near 0; the angle-axis norm is not.
  return Eigen::AngleAxisd(r).angle();
}

double translationError(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  return (a.translation() - b.translation()).norm();
}

namespace {

// One evaluation, in phases: the truth frames in stamp order, result frames paired with them, then
// frame by frame the markers compared and identity-swap runs followed, then the summary figures.
class Evaluation {
 public:
  Evaluation(const std::vector<TruthFrame>& truth, const std::vector<ResultFrame>& result, const Options& options)
      : truth_(truth), result_(result), options_(options) {}

  Report run() {
    rep_.truth_frames = truth_.size();
    rep_.result_frames = result_.size();
    sortTruth();
    pairFrames();
    indexMarkers();
    rep_.frames.resize(truth_.size());
    for (std::size_t k = 0; k < order_.size(); ++k) evaluateFrame(k);
    for (std::size_t i = 0; i < runs_.size(); ++i)
      if (runs_[i].length > 0) closeRun(static_cast<int>(i));
    summarise();
    return rep_;
  }

 private:
  // The truth frames' order by stamp, and the pairing tolerance.
  void sortTruth() {
    order_.resize(truth_.size());
    std::iota(order_.begin(), order_.end(), 0);
    std::stable_sort(order_.begin(), order_.end(),
                     [&](std::size_t a, std::size_t b) { return truth_[a].markers.stamp < truth_[b].markers.stamp; });
    for (std::size_t i : order_) stamps_.push_back(truth_[i].markers.stamp);
    std::vector<double> spacing;
    for (std::size_t k = 1; k < stamps_.size(); ++k)
      if (stamps_[k] > stamps_[k - 1]) spacing.push_back(stamps_[k] - stamps_[k - 1]);
    rep_.stamp_tolerance = options_.stamp_tolerance >= 0.0 ? options_.stamp_tolerance
                           : spacing.empty()               ? 1e-6
                                                           : 0.5 * median(spacing);
  }

  // Pairs every result frame with the nearest truth stamp; a truth frame keeps the closest result.
  void pairFrames() {
    match_.assign(truth_.size(), -1);  // by sorted truth index
    std::vector<double> match_dt(truth_.size(), std::numeric_limits<double>::infinity());
    for (std::size_t r = 0; r < result_.size(); ++r) {
      const double t = result_[r].markers.stamp;
      const auto it = std::lower_bound(stamps_.begin(), stamps_.end(), t);
      int best = -1;
      double best_dt = std::numeric_limits<double>::infinity();
      for (auto c : {it, it == stamps_.begin() ? it : it - 1}) {
        if (c == stamps_.end()) continue;
        const double dt = std::fabs(*c - t);
        if (dt < best_dt) {
          best_dt = dt;
          best = static_cast<int>(c - stamps_.begin());
        }
      }
      if (best < 0 || best_dt > rep_.stamp_tolerance + 1e-12) {
        ++rep_.unmatched_result_frames;
        continue;
      }
      if (match_[static_cast<std::size_t>(best)] >= 0) {
        ++rep_.unmatched_result_frames;  // a duplicate: the farther one counts as unmatched
        if (best_dt >= match_dt[static_cast<std::size_t>(best)]) continue;
      }
      match_[static_cast<std::size_t>(best)] = static_cast<int>(r);
      match_dt[static_cast<std::size_t>(best)] = best_dt;
    }
  }

  // A dense index per marker id of the truth.
  void indexMarkers() {
    for (const TruthFrame& tf : truth_)
      for (const MarkerState& m : tf.markers.markers) marker_index_.emplace(m.id, 0);
    int k = 0;
    for (auto& kv : marker_index_) kv.second = k++;
    rep_.markers = marker_index_.size();
    runs_.resize(marker_index_.size());
    ids_by_index_.resize(marker_index_.size());
    for (const auto& kv : marker_index_) ids_by_index_[static_cast<std::size_t>(kv.second)] = kv.first;
    ever_swapped_.assign(marker_index_.size(), false);
    truth_cam_.resize(marker_index_.size());
    truth_head_.resize(marker_index_.size());
  }

  // Truth frame k (in stamp order) against its result frame, if any.
  void evaluateFrame(std::size_t k) {
    const TruthFrame& tf = truth_[order_[k]];
    FrameFigures& ff = rep_.frames[k];
    ff.stamp = tf.markers.stamp;
    ff.frame = tf.markers.frame;
    ff.tracked_rms = ff.estimated_rms = ff.tracked_max = kNaN;
    ff.rotation_error = ff.translation_error = kNaN;

    // Truth in both frames, by dense marker index.
    const Eigen::Isometry3d head_from_camera_true = tf.camera_from_head.inverse();
    truth_markers_.clear();  // dense indices present and finite this frame
    for (const MarkerState& m : tf.markers.markers) {
      if (!m.position.allFinite()) continue;
      const int i = marker_index_[m.id];
      truth_cam_[static_cast<std::size_t>(i)] = m.position;
      truth_head_[static_cast<std::size_t>(i)] = head_from_camera_true * m.position;
      truth_markers_.push_back(i);
    }
    ff.num_markers = static_cast<int>(truth_markers_.size());

    confused_.assign(marker_index_.size(), false);
    confused_tracked_.assign(marker_index_.size(), false);
    confused_with_.assign(marker_index_.size(), 0);
    if (match_[k] >= 0) {
      compareFrame(tf, result_[static_cast<std::size_t>(match_[k])], ff);
    } else {
      ff.num_lost = ff.num_markers;
    }
    followSwapRuns(k);
  }

  // The matched result frame's head pose and markers against the truth.
  void compareFrame(const TruthFrame& tf, const ResultFrame& rf, FrameFigures& ff) {
    ++rep_.matched_frames;
    ff.matched = true;
    ff.num_false_tracking = static_cast<int>(rf.markers.num_false_tracking);
    ff.num_conflicts = static_cast<int>(rf.markers.num_conflicts);
    ff.has_head_pose = rf.has_head_pose;
    if (rf.has_head_pose) {
      ++rep_.head_pose_frames;
      ff.rotation_error = rotationError(tf.camera_from_head, rf.camera_from_head);
      ff.translation_error = translationError(tf.camera_from_head, rf.camera_from_head);
      rotation_.push_back(ff.rotation_error);
      translation_.push_back(ff.translation_error);
    }
    const Eigen::Isometry3d head_from_camera_est = rf.camera_from_head.inverse();
    std::unordered_map<std::uint32_t, const MarkerState*> by_id;
    for (const MarkerState& m : rf.markers.markers) by_id[m.id] = &m;

    std::vector<double> frame_tracked, frame_estimated;
    for (int i : truth_markers_) {
      const auto it = by_id.find(ids_by_index_[static_cast<std::size_t>(i)]);
      const MarkerState* m = it == by_id.end() ? nullptr : it->second;
      if (!m || !outputs(m->status) || !m->position.allFinite()) {
        ++ff.num_lost;
        continue;
      }
      const bool tracked = m->status == MarkerStatus::Tracked;
      ++(tracked ? ff.num_tracked : ff.num_estimated);
      bool have_head = true, have_camera = rf.has_head_pose;
      Eigen::Vector3d in_head = Eigen::Vector3d::Zero(), in_camera = Eigen::Vector3d::Zero();
      if (rf.markers_in_head_frame) {
        in_head = m->position;
        if (have_camera) in_camera = rf.camera_from_head * m->position;
      } else {
        in_camera = m->position;
        have_camera = true;
        have_head = rf.has_head_pose;
        if (have_head) in_head = head_from_camera_est * m->position;
      }
      if (have_head) {
        const double e = (in_head - truth_head_[static_cast<std::size_t>(i)]).norm();
        (tracked ? tracked_head_ : estimated_head_).push_back(e);
        (tracked ? frame_tracked : frame_estimated).push_back(e);
        markConfusion(i, in_head, e, tracked);
      }
      if (have_camera) {
        const double e = (in_camera - truth_cam_[static_cast<std::size_t>(i)]).norm();
        (tracked ? tracked_camera_ : estimated_camera_).push_back(e);
      }
    }
    ff.tracked_rms = rmsOf(frame_tracked);
    ff.estimated_rms = rmsOf(frame_estimated);
    if (!frame_tracked.empty()) ff.tracked_max = *std::max_element(frame_tracked.begin(), frame_tracked.end());

    const double n_truth = std::max(1, ff.num_markers);
    const double n_result = rf.markers.markers.empty() ? n_truth : static_cast<double>(rf.markers.markers.size());
    false_rates_.push_back(ff.num_false_tracking / n_result);
    conflict_rates_.push_back(ff.num_conflicts / n_result);
    output_fractions_.push_back((ff.num_tracked + ff.num_estimated) / n_truth);
    tracked_fractions_.push_back(ff.num_tracked / n_truth);
    estimated_fractions_.push_back(ff.num_estimated / n_truth);
    rep_.lost_samples += static_cast<std::size_t>(ff.num_lost);
    rep_.max_lost_in_frame = std::max(rep_.max_lost_in_frame, ff.num_lost);
  }

  // Marker i's output (head frame, `error` from its own truth) closer to another marker's truth?
  void markConfusion(int i, const Eigen::Vector3d& in_head, double error, bool tracked) {
    double best = error;
    int other = -1;
    for (int j : truth_markers_) {
      if (j == i) continue;
      const double d = (in_head - truth_head_[static_cast<std::size_t>(j)]).squaredNorm();
      if (d < best * best) {
        best = std::sqrt(d);
        other = j;
      }
    }
    if (other >= 0) {
      confused_[static_cast<std::size_t>(i)] = true;
      confused_tracked_[static_cast<std::size_t>(i)] = tracked;
      confused_with_[static_cast<std::size_t>(i)] = ids_by_index_[static_cast<std::size_t>(other)];
    }
  }

  // Each marker's run of confused frames grows with frame k, or ends before it.
  void followSwapRuns(std::size_t k) {
    for (std::size_t i = 0; i < runs_.size(); ++i) {
      if (confused_[i]) {
        SwapRun& run = runs_[i];
        if (run.length == 0) run.start = static_cast<int>(k);
        ++run.length;
        run.tracked += confused_tracked_[i] ? 1 : 0;
        ++run.others[confused_with_[i]];
      } else if (runs_[i].length > 0) {
        closeRun(static_cast<int>(i));
      }
    }
  }

  // A run long enough is an identity swap.
  void closeRun(int marker) {
    SwapRun& run = runs_[static_cast<std::size_t>(marker)];
    if (run.length >= options_.swap_min_frames && run.length > 0) {
      SwapEvent ev;
      ev.marker_id = ids_by_index_[static_cast<std::size_t>(marker)];
      int best = -1;
      for (const auto& kv : run.others)
        if (kv.second > best) {
          best = kv.second;
          ev.other_id = kv.first;
        }
      ev.first_frame = rep_.frames[static_cast<std::size_t>(run.start)].frame;
      ev.last_frame = rep_.frames[static_cast<std::size_t>(run.start + run.length - 1)].frame;
      ev.length = run.length;
      ev.tracked_frames = run.tracked;
      rep_.swaps.push_back(ev);
      ever_swapped_[static_cast<std::size_t>(marker)] = true;
      for (int k = run.start; k < run.start + run.length; ++k) ++rep_.frames[static_cast<std::size_t>(k)].num_swapped;
    }
    run = SwapRun{};
  }

  void summarise() {
    std::sort(rep_.swaps.begin(), rep_.swaps.end(), [](const SwapEvent& a, const SwapEvent& b) {
      return a.first_frame != b.first_frame ? a.first_frame < b.first_frame : a.marker_id < b.marker_id;
    });
    rep_.identity_swaps = rep_.swaps.size();
    rep_.tracked_identity_swaps = static_cast<std::size_t>(
        std::count_if(rep_.swaps.begin(), rep_.swaps.end(), [](const SwapEvent& s) { return s.tracked_frames > 0; }));
    rep_.swapped_markers = static_cast<std::size_t>(std::count(ever_swapped_.begin(), ever_swapped_.end(), true));

    rep_.tracked_head = computeStats(tracked_head_);
    rep_.estimated_head = computeStats(estimated_head_);
    rep_.tracked_camera = computeStats(tracked_camera_);
    rep_.estimated_camera = computeStats(estimated_camera_);
    rep_.rotation = computeStats(rotation_);
    rep_.translation = computeStats(translation_);
    auto mean = [](const std::vector<double>& v) {
      return v.empty() ? 0.0 : std::accumulate(v.begin(), v.end(), 0.0) / static_cast<double>(v.size());
    };
    rep_.false_tracking_rate = mean(false_rates_);
    rep_.conflict_rate = mean(conflict_rates_);
    rep_.output_fraction = mean(output_fractions_);
    rep_.min_output_fraction =
        output_fractions_.empty() ? 0.0 : *std::min_element(output_fractions_.begin(), output_fractions_.end());
    rep_.tracked_fraction = mean(tracked_fractions_);
    rep_.estimated_fraction = mean(estimated_fractions_);
  }

  const std::vector<TruthFrame>& truth_;
  const std::vector<ResultFrame>& result_;
  const Options& options_;
  Report rep_;

  std::vector<std::size_t> order_;             // truth frames by stamp
  std::vector<double> stamps_;                 // their stamps
  std::vector<int> match_;                     // by sorted truth index: the result frame, or -1
  std::map<std::uint32_t, int> marker_index_;  // id -> dense index
  std::vector<std::uint32_t> ids_by_index_;
  std::vector<SwapRun> runs_;
  std::vector<bool> ever_swapped_;

  // This frame's truth by dense index (camera and true head frame), the indices present, and the
  // markers closer to another's truth (with whose).
  std::vector<Eigen::Vector3d> truth_cam_, truth_head_;
  std::vector<int> truth_markers_;
  std::vector<bool> confused_;
  std::vector<bool> confused_tracked_;  // ... and TRACKED there
  std::vector<std::uint32_t> confused_with_;

  std::vector<double> tracked_head_, estimated_head_, tracked_camera_, estimated_camera_, rotation_, translation_;
  std::vector<double> false_rates_, conflict_rates_, output_fractions_, tracked_fractions_, estimated_fractions_;
};

}  // namespace

Report evaluate(const std::vector<TruthFrame>& truth, const std::vector<ResultFrame>& result, const Options& options) {
  if (truth.empty()) throw std::invalid_argument("evaluation: the ground truth has no frames");
  return Evaluation(truth, result, options).run();
}

// ---- Reports ---------------------------------------------------------------------------------

namespace {

std::string num(double v, int decimals) {
  if (!std::isfinite(v)) return "-";
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
  return buf;
}

std::string statsRow(const char* label, const ErrorStats& s, double unit) {
  char buf[160];
  if (s.count == 0) {
    std::snprintf(buf, sizeof buf, "  %-26s %9zu %9s %9s %9s\n", label, s.count, "-", "-", "-");
  } else {
    std::snprintf(buf, sizeof buf, "  %-26s %9zu %9.3f %9.3f %9.3f\n", label, s.count, s.rms * unit, s.p95 * unit, s.max * unit);
  }
  return buf;
}

std::string jsonNumber(double v) {
  if (!std::isfinite(v)) return "null";
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.9g", v);
  return buf;
}

// Stamps may be Unix times: keep nanoseconds.
std::string jsonStamp(double v) {
  if (!std::isfinite(v)) return "null";
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.9f", v);
  return buf;
}

std::string jsonStats(const ErrorStats& s, const char* unit) {
  std::ostringstream o;
  o << "{\"count\": " << s.count << ", \"mean_" << unit << "\": " << jsonNumber(s.mean) << ", \"rms_" << unit
    << "\": " << jsonNumber(s.rms) << ", \"p95_" << unit << "\": " << jsonNumber(s.p95) << ", \"p99_" << unit
    << "\": " << jsonNumber(s.p99) << ", \"max_" << unit << "\": " << jsonNumber(s.max) << "}";
  return o.str();
}

}  // namespace

std::vector<StageTime> readStageTimes(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error("cannot open stage time file '" + path + "'");
  std::vector<StageTime> out;
  std::map<std::string, std::size_t> index;
  std::string line;
  for (int n = 1; std::getline(in, line); ++n) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty() || line[0] == '#') continue;
    const auto comma = line.find(',');
    const std::string stage = line.substr(0, comma);
    if (comma == std::string::npos || stage.empty())
      throw std::runtime_error(path + ":" + std::to_string(n) + ": expected 'stage,seconds', got '" + line + "'");
    const std::string value = line.substr(comma + 1);
    if (n == 1 && stage == "stage") continue;  // header
    char* end = nullptr;
    const double seconds = std::strtod(value.c_str(), &end);
    while (end && (*end == ' ' || *end == '\t')) ++end;
    if (value.empty() || end == value.c_str() || *end != '\0' || !std::isfinite(seconds) || seconds < 0.0)
      throw std::runtime_error(path + ":" + std::to_string(n) + ": '" + value + "' is not a time in seconds >= 0");
    const auto it = index.find(stage);
    if (it == index.end()) {
      index[stage] = out.size();
      out.push_back(StageTime{stage, seconds});
    } else {
      out[it->second].seconds += seconds;
    }
  }
  if (out.empty()) throw std::runtime_error("stage time file '" + path + "' has no rows");
  return out;
}

namespace {
double totalSeconds(const std::vector<StageTime>& stages) {
  double t = 0.0;
  for (const StageTime& s : stages) t += s.seconds;
  return t;
}
}  // namespace

std::string summaryTable(const Report& r, const std::vector<StageTime>& stages) {
  std::ostringstream o;
  const double mm = 1000.0, deg = 180.0 / M_PI;
  o << "mirror_mocap evaluation\n";
  o << "  frames: truth " << r.truth_frames << ", result " << r.result_frames << ", matched " << r.matched_frames
    << " (stamp tolerance " << num(r.stamp_tolerance * 1000.0, 2) << " ms";
  if (r.unmatched_result_frames) o << "; " << r.unmatched_result_frames << " result frames without truth";
  o << "); markers " << r.markers << "\n\n";
  char head[160];
  std::snprintf(head, sizeof head, "  %-26s %9s %9s %9s %9s\n", "3D error", "samples", "RMS mm", "p95 mm", "max mm");
  o << head;
  o << statsRow("tracked   (head frame)", r.tracked_head, mm);
  o << statsRow("estimated (head frame)", r.estimated_head, mm);
  o << statsRow("tracked   (camera frame)", r.tracked_camera, mm);
  o << statsRow("estimated (camera frame)", r.estimated_camera, mm);
  o << "\n";
  if (r.head_pose_frames > 0) {
    o << "  head pose (" << r.head_pose_frames << " frames): rotation RMS " << num(r.rotation.rms * deg, 3) << " deg (max "
      << num(r.rotation.max * deg, 3) << "), translation RMS " << num(r.translation.rms * mm, 3) << " mm (max "
      << num(r.translation.max * mm, 3) << ")\n";
  } else {
    o << "  head pose: no estimated pose in the result\n";
  }
  o << "  false tracking per frame  " << num(r.false_tracking_rate * 100.0, 2) << " %   (paper: 7.45 %)\n";
  o << "  conflicts per frame       " << num(r.conflict_rate * 100.0, 2) << " %   (paper: 0.34 %)\n";
  o << "  markers output per frame  " << num(r.output_fraction * 100.0, 2) << " % (worst frame "
    << num(r.min_output_fraction * 100.0, 2) << " %): tracked " << num(r.tracked_fraction * 100.0, 2) << " %, estimated "
    << num(r.estimated_fraction * 100.0, 2) << " %\n";
  o << "  lost samples              " << r.lost_samples << " (at most " << r.max_lost_in_frame << " in a frame)\n";
  o << "  identity swaps            " << r.identity_swaps << " (" << r.swapped_markers << " markers; " << r.tracked_identity_swaps
    << " while TRACKED)\n";
  if (!stages.empty()) {
    const double total = totalSeconds(stages);
    o << "\n  CPU time by stage (total " << num(total, 3) << " s";
    if (r.result_frames > 0 && total > 0.0) o << ", " << num(r.result_frames / total, 2) << " frames/s";
    o << ")\n";
    for (const StageTime& s : stages) {
      char buf[160];
      std::snprintf(buf, sizeof buf, "    %-28s %10.3f s %7.2f %%\n", s.stage.c_str(), s.seconds,
                    total > 0.0 ? 100.0 * s.seconds / total : 0.0);
      o << buf;
    }
  }
  return o.str();
}

std::string toJson(const Report& r, bool include_frames, const std::vector<StageTime>& stages) {
  std::ostringstream o;
  o << "{\n";
  o << "  \"truth_frames\": " << r.truth_frames << ",\n";
  o << "  \"result_frames\": " << r.result_frames << ",\n";
  o << "  \"matched_frames\": " << r.matched_frames << ",\n";
  o << "  \"unmatched_result_frames\": " << r.unmatched_result_frames << ",\n";
  o << "  \"markers\": " << r.markers << ",\n";
  o << "  \"stamp_tolerance_s\": " << jsonNumber(r.stamp_tolerance) << ",\n";
  o << "  \"error_head_frame\": {\"tracked\": " << jsonStats(r.tracked_head, "m")
    << ", \"estimated\": " << jsonStats(r.estimated_head, "m") << "},\n";
  o << "  \"error_camera_frame\": {\"tracked\": " << jsonStats(r.tracked_camera, "m")
    << ", \"estimated\": " << jsonStats(r.estimated_camera, "m") << "},\n";
  o << "  \"head_pose\": {\"frames\": " << r.head_pose_frames << ", \"rotation\": " << jsonStats(r.rotation, "rad")
    << ", \"translation\": " << jsonStats(r.translation, "m") << "},\n";
  o << "  \"false_tracking_rate\": " << jsonNumber(r.false_tracking_rate) << ",\n";
  o << "  \"conflict_rate\": " << jsonNumber(r.conflict_rate) << ",\n";
  o << "  \"output_fraction\": " << jsonNumber(r.output_fraction) << ",\n";
  o << "  \"min_output_fraction\": " << jsonNumber(r.min_output_fraction) << ",\n";
  o << "  \"tracked_fraction\": " << jsonNumber(r.tracked_fraction) << ",\n";
  o << "  \"estimated_fraction\": " << jsonNumber(r.estimated_fraction) << ",\n";
  o << "  \"lost_samples\": " << r.lost_samples << ",\n";
  o << "  \"max_lost_in_frame\": " << r.max_lost_in_frame << ",\n";
  o << "  \"identity_swaps\": " << r.identity_swaps << ",\n";
  o << "  \"swapped_markers\": " << r.swapped_markers << ",\n";
  o << "  \"tracked_identity_swaps\": " << r.tracked_identity_swaps << ",\n";
  o << "  \"swaps\": [";
  for (std::size_t k = 0; k < r.swaps.size(); ++k) {
    const SwapEvent& s = r.swaps[k];
    o << (k ? ", " : "") << "{\"marker_id\": " << s.marker_id << ", \"other_id\": " << s.other_id
      << ", \"first_frame\": " << s.first_frame << ", \"last_frame\": " << s.last_frame << ", \"length\": " << s.length
      << ", \"tracked_frames\": " << s.tracked_frames << "}";
  }
  o << "]";
  if (!stages.empty()) {
    const double total = totalSeconds(stages);
    o << ",\n  \"cpu_time\": {\"total_s\": " << jsonNumber(total) << ", \"stages\": [";
    for (std::size_t k = 0; k < stages.size(); ++k) {
      std::string name;
      for (char c : stages[k].stage) {
        if (c == '"' || c == '\\') name += '\\';
        if (static_cast<unsigned char>(c) >= 0x20) name += c;
      }
      o << (k ? ", " : "") << "{\"stage\": \"" << name << "\", \"seconds\": " << jsonNumber(stages[k].seconds)
        << ", \"fraction\": " << jsonNumber(total > 0.0 ? stages[k].seconds / total : 0.0) << "}";
    }
    o << "]}";
  }
  if (include_frames) {
    o << ",\n  \"frames\": [\n";
    for (std::size_t k = 0; k < r.frames.size(); ++k) {
      const FrameFigures& f = r.frames[k];
      o << "    {\"frame\": " << f.frame << ", \"stamp_s\": " << jsonStamp(f.stamp)
        << ", \"matched\": " << (f.matched ? "true" : "false") << ", \"markers\": " << f.num_markers
        << ", \"tracked\": " << f.num_tracked << ", \"estimated\": " << f.num_estimated << ", \"lost\": " << f.num_lost
        << ", \"false_tracking\": " << f.num_false_tracking << ", \"conflicts\": " << f.num_conflicts
        << ", \"swapped\": " << f.num_swapped << ", \"tracked_rms_m\": " << jsonNumber(f.tracked_rms)
        << ", \"estimated_rms_m\": " << jsonNumber(f.estimated_rms) << ", \"tracked_max_m\": " << jsonNumber(f.tracked_max)
        << ", \"rotation_error_rad\": " << jsonNumber(f.rotation_error)
        << ", \"translation_error_m\": " << jsonNumber(f.translation_error) << "}" << (k + 1 < r.frames.size() ? "," : "")
        << "\n";
    }
    o << "  ]";
  }
  o << "\n}\n";
  return o.str();
}

// ---- Plots -----------------------------------------------------------------------------------

namespace {

struct Series {
  std::string name;
  cv::Scalar colour;
  std::vector<double> values;  // NaN: gap
};

// A line chart over time with axes, ticks and a legend, drawn with OpenCV.
cv::Mat lineChart(const std::string& title, const std::string& y_label, const std::vector<double>& t,
                  const std::vector<Series>& series) {
  const int width = 1100, height = 500, left = 80, right = 20, top = 64, bottom = 56;
  cv::Mat img(height, width, CV_8UC3, cv::Scalar(255, 255, 255));
  const cv::Rect area(left, top, width - left - right, height - top - bottom);
  double t0 = t.empty() ? 0.0 : t.front(), t1 = t.empty() ? 1.0 : t.back();
  if (!(t1 > t0)) t1 = t0 + 1.0;
  double ymax = 0.0, ymin = 0.0;
  for (const Series& s : series)
    for (double v : s.values)
      if (std::isfinite(v)) {
        ymax = std::max(ymax, v);
        ymin = std::min(ymin, v);
      }
  if (!(ymax > 0.0)) ymax = 1.0;
  // A round top: 1, 2 or 5 x 10^k.
  auto roundUp = [](double v) {
    const double mag = std::pow(10.0, std::floor(std::log10(v)));
    for (double m : {1.0, 2.0, 5.0, 10.0})
      if (m * mag >= v) return m * mag;
    return 10.0 * mag;
  };
  const double ytop = roundUp(ymax);
  // Ticks every fifth of the top; below 0 as many of them as the lowest value needs.
  const double ystep = ytop / 5.0;
  const int ticks_below = ymin < 0.0 ? static_cast<int>(std::ceil(-ymin / ystep - 1e-9)) : 0;
  const double ybottom = -ystep * ticks_below;
  auto clampY = [&](double v) { return std::clamp(v, ybottom, ytop); };
  auto px = [&](double tt, double v) {
    return cv::Point(area.x + static_cast<int>(std::lround((tt - t0) / (t1 - t0) * area.width)),
                     area.y + area.height - static_cast<int>(std::lround((v - ybottom) / (ytop - ybottom) * area.height)));
  };
  const cv::Scalar grid(225, 225, 225), ink(40, 40, 40);
  const int font = cv::FONT_HERSHEY_SIMPLEX;
  for (int k = -ticks_below; k <= 5; ++k) {
    const double v = ytop * k / 5.0;
    const cv::Point p = px(t0, v);
    cv::line(img, p, cv::Point(area.x + area.width, p.y), grid, 1);
    cv::putText(img, num(v, v < 10 && ytop < 10 ? 2 : 0), cv::Point(6, p.y + 5), font, 0.45, ink, 1, cv::LINE_AA);
  }
  for (int k = 0; k <= 10; ++k) {
    const double tt = t0 + (t1 - t0) * k / 10.0;
    const cv::Point p = px(tt, ybottom);
    cv::line(img, p, cv::Point(p.x, area.y), grid, 1);
    cv::putText(img, num(tt - t0, 1), cv::Point(p.x - 12, p.y + 20), font, 0.45, ink, 1, cv::LINE_AA);
  }
  cv::rectangle(img, area, ink, 1);
  cv::putText(img, title, cv::Point(left, 24), font, 0.65, ink, 1, cv::LINE_AA);
  cv::putText(img, "time (s)", cv::Point(area.x + area.width / 2 - 30, height - 12), font, 0.5, ink, 1, cv::LINE_AA);
  cv::putText(img, y_label, cv::Point(6, top - 8), font, 0.45, ink, 1, cv::LINE_AA);
  int legend_x = width - right - 10;
  for (auto it = series.rbegin(); it != series.rend(); ++it) {
    int base = 0;
    const cv::Size sz = cv::getTextSize(it->name, font, 0.5, 1, &base);
    legend_x -= sz.width + 40;
    cv::line(img, cv::Point(legend_x, 44), cv::Point(legend_x + 24, 44), it->colour, 2);
    cv::putText(img, it->name, cv::Point(legend_x + 30, 49), font, 0.5, ink, 1, cv::LINE_AA);
  }
  for (const Series& s : series) {
    for (std::size_t k = 1; k < s.values.size() && k < t.size(); ++k) {
      if (!std::isfinite(s.values[k - 1]) || !std::isfinite(s.values[k])) continue;
      cv::line(img, px(t[k - 1], clampY(s.values[k - 1])), px(t[k], clampY(s.values[k])), s.colour, 2, cv::LINE_AA);
    }
    // Isolated samples (between gaps) as dots, so that they stay visible.
    for (std::size_t k = 0; k < s.values.size() && k < t.size(); ++k) {
      const bool prev = k > 0 && std::isfinite(s.values[k - 1]);
      const bool next = k + 1 < s.values.size() && std::isfinite(s.values[k + 1]);
      if (std::isfinite(s.values[k]) && !prev && !next) cv::circle(img, px(t[k], clampY(s.values[k])), 2, s.colour, -1);
    }
  }
  return img;
}

}  // namespace

std::vector<std::pair<std::string, cv::Mat>> plotImages(const Report& r) {
  std::vector<double> t;
  for (const FrameFigures& f : r.frames) t.push_back(f.stamp);
  auto series = [&](auto get, double scale) {
    std::vector<double> v;
    for (const FrameFigures& f : r.frames) v.push_back(f.matched ? get(f) * scale : kNaN);
    return v;
  };
  const cv::Scalar blue(200, 90, 20), orange(20, 130, 240), red(40, 40, 220), green(60, 160, 60), grey(120, 120, 120),
      purple(160, 60, 140);
  std::vector<std::pair<std::string, cv::Mat>> plots;
  plots.emplace_back(
      "error_over_time.png",
      lineChart("3D marker error per frame (head frame)", "mm", t,
                {{"tracked RMS", blue, series([](const FrameFigures& f) { return f.tracked_rms; }, 1000.0)},
                 {"tracked max", grey, series([](const FrameFigures& f) { return f.tracked_max; }, 1000.0)},
                 {"estimated RMS", orange, series([](const FrameFigures& f) { return f.estimated_rms; }, 1000.0)}}));
  plots.emplace_back(
      "tracking_errors.png",
      lineChart("Tracking errors per frame (cf. paper Fig. 13-14)", "markers", t,
                {{"false tracking", red, series([](const FrameFigures& f) { return double(f.num_false_tracking); }, 1.0)},
                 {"conflicts", blue, series([](const FrameFigures& f) { return double(f.num_conflicts); }, 1.0)},
                 {"estimated", orange, series([](const FrameFigures& f) { return double(f.num_estimated); }, 1.0)},
                 {"lost", grey, series([](const FrameFigures& f) { return double(f.num_lost); }, 1.0)},
                 {"swapped", purple, series([](const FrameFigures& f) { return double(f.num_swapped); }, 1.0)}}));
  plots.emplace_back(
      "head_pose_error.png",
      lineChart("Head pose error per frame", "deg / mm", t,
                {{"rotation (deg)", green, series([](const FrameFigures& f) { return f.rotation_error; }, 180.0 / M_PI)},
                 {"translation (mm)", blue, series([](const FrameFigures& f) { return f.translation_error; }, 1000.0)}}));
  return plots;
}

void createPlotDirectory(const std::string& directory) {
  std::error_code ec;
  std::filesystem::create_directories(directory, ec);
  if (ec || !std::filesystem::is_directory(directory))
    throw std::runtime_error("cannot create plot directory '" + directory + "': " + ec.message());
}

void writePng(const std::string& path, const cv::Mat& image) { writeImageFile(path, "plot", image, ".png"); }

void writeLineChart(const std::string& path, const std::string& title, const std::string& y_label, const std::vector<double>& t,
                    const std::vector<PlotSeries>& series) {
  std::vector<Series> drawn;
  for (const PlotSeries& p : series) drawn.push_back({p.name, cv::Scalar(p.bgr[0], p.bgr[1], p.bgr[2]), p.values});
  writePng(path, lineChart(title, y_label, t, drawn));
}

std::vector<std::string> writePlots(const Report& r, const std::string& directory) {
  createPlotDirectory(directory);
  std::vector<std::string> written;
  for (const auto& p : plotImages(r)) {
    const std::string path = (std::filesystem::path(directory) / p.first).string();
    writePng(path, p.second);
    written.push_back(path);
  }
  return written;
}

cv::Mat stageTimePlotImage(const std::vector<StageTime>& stages) {
  const int row = 34, left = 260, right = 140, top = 56;
  const int width = 1100, height = top + row * static_cast<int>(std::max<std::size_t>(stages.size(), 1)) + 30;
  cv::Mat img(height, width, CV_8UC3, cv::Scalar(255, 255, 255));
  const cv::Scalar ink(40, 40, 40), bar(200, 120, 40);
  const int font = cv::FONT_HERSHEY_SIMPLEX;
  const double total = totalSeconds(stages);
  double largest = 0.0;
  for (const StageTime& s : stages) largest = std::max(largest, s.seconds);
  cv::putText(img, "CPU time by pipeline stage (cf. paper Table 1), total " + num(total, 3) + " s", cv::Point(20, 30), font, 0.65,
              ink, 1, cv::LINE_AA);
  for (std::size_t k = 0; k < stages.size(); ++k) {
    const int y = top + row * static_cast<int>(k);
    const double share = total > 0.0 ? stages[k].seconds / total : 0.0;
    const int len = largest > 0.0 ? static_cast<int>(std::lround(stages[k].seconds / largest * (width - left - right))) : 0;
    cv::putText(img, stages[k].stage, cv::Point(20, y + 20), font, 0.5, ink, 1, cv::LINE_AA);
    cv::rectangle(img, cv::Rect(left, y + 4, std::max(len, 1), row - 10), bar, cv::FILLED);
    cv::putText(img, num(share * 100.0, 1) + " %", cv::Point(left + len + 8, y + 20), font, 0.5, ink, 1, cv::LINE_AA);
  }
  return img;
}

std::string writeStageTimePlot(const std::vector<StageTime>& stages, const std::string& directory) {
  createPlotDirectory(directory);
  const std::string path = (std::filesystem::path(directory) / kStageTimePlotName).string();
  writePng(path, stageTimePlotImage(stages));
  return path;
}

}  // namespace evaluation
}  // namespace core
}  // namespace mirror_mocap
