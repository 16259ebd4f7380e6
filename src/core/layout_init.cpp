#include "mirror_mocap/core/layout_init.h"

#include <Eigen/SVD>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <functional>
#include <memory>
#include <numeric>

#include "mirror_mocap/core/colour_classes.h"
#include "mirror_mocap/core/rigid_transform.h"
#include "mirror_mocap/core/yaml_io.h"

namespace mirror_mocap {
namespace core {

// ---- AutoInitSequence --------------------------------------------------------------------------

AutoInitSequence::AutoInitSequence(const AutoInitParams& params, const MarkerLayout& head_layout)
    : params_(params), head_layout_(head_layout) {
  validateAutoInitParams(params);
}

AutoInitSequence::Step AutoInitSequence::addFrame(const CandidateFrame& head_frame) {
  // A failed attempt: not enough consistent candidates (no face in view, say).
  return attempts_.addFrame([&] { return std::make_unique<AutoInitialiser>(params_, head_layout_); },
                            [&](AutoInitialiser& initialiser) { initialiser.addFrame(head_frame); },
                            [&](const AutoInitialiser& initialiser) {
                              layout_ = initialiser.layout(&stats_);
                              layout_.frame_id = head_layout_.markers.empty() ? std::string("head") : head_layout_.frame_id;
                            });
}

// ---- helpers ------------------------------------------------------------------------------------

namespace {

std::vector<std::vector<int>> byColour(const CandidateFrame& frame) {
  std::vector<std::vector<int>> out;
  for (std::size_t c = 0; c < frame.candidates.size(); ++c) {
    const Candidate& cand = frame.candidates[c];
    if (!cand.position.allFinite()) continue;
    if (cand.colour_class >= out.size()) out.resize(cand.colour_class + 1);
    out[cand.colour_class].push_back(static_cast<int>(c));
  }
  return out;
}

int nearestOfColour(const CandidateFrame& frame, const std::vector<std::vector<int>>& colours, std::uint8_t colour,
                    const Eigen::Vector3d& p, double gate) {
  if (colour >= colours.size()) return -1;
  int best = -1;
  double best_d2 = gate * gate;
  for (const int c : colours[colour]) {
    const double d2 = (frame.candidates[c].position - p).squaredNorm();
    if (d2 <= best_d2) best_d2 = d2, best = c;
  }
  return best;
}

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return std::numeric_limits<double>::infinity();
  const std::size_t k = std::min(v.size() - 1, static_cast<std::size_t>(std::floor(q * (v.size() - 1) + 0.5)));
  std::nth_element(v.begin(), v.begin() + k, v.end());
  return v[k];
}

std::string mm(double metres) {
  char text[32];
  std::snprintf(text, sizeof(text), "%.2f mm", 1e3 * metres);
  return text;
}

std::string percent(double share) {
  char text[32];
  std::snprintf(text, sizeof(text), "%.1f %%", 100.0 * share);
  return text;
}

// A rigidity figure of one series over the watched frames (NaN: not seen in that frame): at each
// seen frame the median of the seen values within `smoothing` frames around it, its magnitude at
// `percentile_q` over the seen frames, so that triangulation noise and a frame or two of a wrong
// candidate drop out while a face's motion (which lasts longer) stays. Infinity when fewer than
// `min_frames` frames were seen. `dev` and `window` are scratch.
double smoothedPercentile(const std::vector<double>& series, int smoothing, double percentile_q, double min_frames,
                          std::vector<double>& dev, std::vector<double>& window) {
  const std::size_t watched = series.size();
  const std::size_t half = static_cast<std::size_t>(smoothing / 2);
  dev.clear();
  for (std::size_t w = 0; w < watched; ++w) {
    if (!std::isfinite(series[w])) continue;
    window.clear();
    const std::size_t first = w >= half ? w - half : 0;
    for (std::size_t v = first; v <= std::min(watched - 1, w + half); ++v) {
      if (std::isfinite(series[v])) window.push_back(series[v]);
    }
    std::nth_element(window.begin(), window.begin() + window.size() / 2, window.end());
    dev.push_back(std::abs(window[window.size() / 2]));
  }
  if (static_cast<double>(dev.size()) < min_frames) return std::numeric_limits<double>::infinity();
  return percentile(dev, percentile_q);
}

// Per node (points[nodes[a]], followed as seen[w][nodes[a]]): how far it moved from the rigid
// motion of the nodes in `set`, fitted frame by frame; per frame the distance, then the median over
// `smoothing` frames, at `percentile` over the frames. Infinity for a node seen in fewer than
// `min_frames` of the fitted frames.
std::vector<double> motionAgainstSet(const std::vector<std::vector<Eigen::Vector3d>>& seen,
                                     const std::vector<Eigen::Vector3d>& points, const std::vector<int>& nodes,
                                     const std::vector<int>& set, int smoothing, double percentile_q, double min_frames) {
  const std::size_t watched = seen.size(), m = nodes.size();
  std::vector<std::vector<double>> away(m, std::vector<double>(watched, NAN));
  std::vector<Eigen::Vector3d> from, to;
  for (std::size_t w = 0; w < watched; ++w) {
    from.clear();
    to.clear();
    for (const int a : set) {
      if (!seen[w][nodes[a]].allFinite()) continue;
      from.push_back(points[nodes[a]]);
      to.push_back(seen[w][nodes[a]]);
    }
    if (from.size() < 4) continue;
    const RigidFit fit = fitRigidTransform(from, to);
    if (!fit.ok) continue;
    const Eigen::Isometry3d pose = fit.isometry();
    for (std::size_t a = 0; a < m; ++a) {
      if (seen[w][nodes[a]].allFinite()) away[a][w] = (seen[w][nodes[a]] - pose * points[nodes[a]]).norm();
    }
  }
  std::vector<double> out(m), dev, window;
  for (std::size_t a = 0; a < m; ++a) out[a] = smoothedPercentile(away[a], smoothing, percentile_q, min_frames, dev, window);
  return out;
}

const char* const kHeadAdvice =
    "designate the head markers instead: a colour class of their own (--head-colour K, or head_colour in the "
    "colours file), their pixels in the first frame (--head-pixels x,y ...), or --pick";

}  // namespace

double spreadAcrossMainAxis(const std::vector<Eigen::Vector3d>& points) {
  if (points.size() < 3) return 0.0;
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& p : points) mean += p;
  mean /= static_cast<double>(points.size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const auto& p : points) cov += (p - mean) * (p - mean).transpose();
  cov /= static_cast<double>(points.size());
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(cov);
  return std::sqrt(std::max(0.0, svd.singularValues()(1)));
}

bool fitRigidMotion(const std::vector<Eigen::Vector3d>& reference, const std::vector<std::uint8_t>& colours,
                    const CandidateFrame& frame, double gate, Eigen::Isometry3d& pose, std::vector<int>* match) {
  const std::vector<std::vector<int>> by_colour = byColour(frame);
  Eigen::Isometry3d current = pose;
  std::vector<int> found(reference.size(), -1);
  bool fitted = false;
  // Shrinking gates: the first fit takes the prediction's error, the last keeps the rigid part.
  for (const double g : {gate, 0.5 * gate, std::max(0.001, 0.25 * gate)}) {
    std::vector<Eigen::Vector3d> from, to;
    std::vector<int> now(reference.size(), -1);
    for (std::size_t i = 0; i < reference.size(); ++i) {
      const int c = nearestOfColour(frame, by_colour, colours[i], current * reference[i], g);
      if (c < 0) continue;
      now[i] = c;
      from.push_back(reference[i]);
      to.push_back(frame.candidates[c].position);
    }
    if (from.size() < 4) break;
    const RigidFit fit = fitRigidTransform(from, to);
    if (!fit.ok) break;
    current = fit.isometry();
    found = now;
    fitted = true;
  }
  if (!fitted) return false;
  pose = current;
  if (match) *match = found;
  return true;
}

std::vector<int> largestClique(const std::vector<std::vector<bool>>& adjacency,
                               const std::function<bool(const std::vector<int>&)>& accept, long max_calls) {
  std::vector<int> best, r;
  long calls = 0;
  const int n = static_cast<int>(adjacency.size());
  std::function<void(std::vector<int>, std::vector<int>)> expand = [&](std::vector<int> p, std::vector<int> x) {
    if (++calls > max_calls) return;
    if (p.empty() && x.empty()) {
      if (r.size() > best.size() && accept(r)) best = r;
      return;
    }
    if (r.size() + p.size() <= best.size()) return;  // cannot beat the best
    // Pivot: the node of P ∪ X with most neighbours in P.
    int pivot = -1;
    std::size_t most = 0;
    for (const std::vector<int>* set : {&p, &x}) {
      for (const int u : *set) {
        std::size_t k = 0;
        for (const int v : p) k += adjacency[u][v];
        if (pivot < 0 || k > most) pivot = u, most = k;
      }
    }
    const std::vector<int> candidates = [&] {
      std::vector<int> out;
      for (const int v : p) {
        if (!adjacency[pivot][v]) out.push_back(v);
      }
      return out;
    }();
    for (const int v : candidates) {
      std::vector<int> p2, x2;
      for (const int u : p) {
        if (adjacency[v][u]) p2.push_back(u);
      }
      for (const int u : x) {
        if (adjacency[v][u]) x2.push_back(u);
      }
      r.push_back(v);
      expand(p2, x2);
      r.pop_back();
      p.erase(std::find(p.begin(), p.end(), v));
      x.push_back(v);
    }
  };
  std::vector<int> all(n);
  std::iota(all.begin(), all.end(), 0);
  expand(all, {});
  return best;
}

int loadHeadColour(const std::string& path) {
  const std::size_t classes = loadColourClasses(path).size();
  const YamlFileReader r("colours file", path);
  if (!r.has(r.root(), "head_colour")) return -1;
  return static_cast<int>(r.integer(r.root()["head_colour"], "head_colour", 0, static_cast<std::int64_t>(classes) - 1));
}

// ---- LayoutInitialiser --------------------------------------------------------------------------

void validateLayoutInitOptions(const LayoutInitOptions& o) {
  validateAutoInitParams(o.auto_init);
  auto require = [](bool ok, const std::string& name, const std::string& what) {
    if (!ok) throw std::invalid_argument("initialisation option '" + name + "' " + what);
  };
  require(o.pixel_tolerance > 0.0 && std::isfinite(o.pixel_tolerance), "pixel_tolerance", "must be > 0 (pixels)");
  require(o.rigidity_frames >= 10, "rigidity_frames", "must be >= 10");
  require(o.rigidity_tolerance > 0.0 && std::isfinite(o.rigidity_tolerance), "rigidity_tolerance", "must be > 0 (metres)");
  require(o.rigidity_min_seen > 0.0 && o.rigidity_min_seen <= 1.0, "rigidity_min_seen", "must be in (0, 1]");
  require(o.rigidity_percentile > 0.0 && o.rigidity_percentile <= 1.0, "rigidity_percentile", "must be in (0, 1]");
  require(o.rigidity_smoothing >= 1 && o.rigidity_smoothing <= 31, "rigidity_smoothing", "must be in 1..31 frames");
  require(o.min_head_markers >= 3, "min_head_markers", "must be >= 3");
  require(o.min_head_spread >= 0.0 && std::isfinite(o.min_head_spread), "min_head_spread", "must be >= 0 (metres)");
  require(o.max_unexplained > 0.0 && o.max_unexplained <= 1.0, "max_unexplained", "must be in (0, 1]");
  require(o.motion_gate > 0.0 && std::isfinite(o.motion_gate), "motion_gate", "must be > 0 (metres)");
  if (o.head_source == HeadMarkerSource::Colour) require(o.head_colour >= 0, "head_colour", "must be a colour class");
  if (o.head_source == HeadMarkerSource::Pixels) {
    require(!o.head_pixels.empty(), "head_pixels", "must name at least one pixel");
  }
}

LayoutInitialiser::LayoutInitialiser(const RigConfig& rig, const LayoutInitOptions& options) : rig_(rig), options_(options) {
  validateLayoutInitOptions(options_);
}

LayoutInitialiser::LayoutInitialiser(const PipelineConfig& config, const LayoutInitOptions& options)
    : LayoutInitialiser(config.rig, options) {
  extractor_ = std::make_unique<MarkerExtractor>(config.colours, config.rig, config.extraction);
  triangulator_ = std::make_unique<CandidateTriangulator>(config.rig, config.triangulation);
}

void LayoutInitialiser::addImage(const cv::Mat& image, PixelFormat format, double stamp, std::uint32_t frame) {
  if (!extractor_) throw std::logic_error("LayoutInitialiser::addImage needs the PipelineConfig constructor");
  if (ready()) return;
  Frame f;
  f.blobs.stamp = stamp;
  f.blobs.frame = frame;
  extractor_->extract(image, format, f.blobs);
  triangulator_->triangulate(f.blobs, f.candidates);
  f.candidates.stamp = stamp;
  f.candidates.frame = frame;
  frames_.push_back(std::move(f));
}

std::size_t LayoutInitialiser::framesWanted() const {
  const std::size_t neutral = first_frame_markers_.markers.empty() ? static_cast<std::size_t>(options_.auto_init.frames) : 1;
  return options_.head_source == HeadMarkerSource::Automatic ? neutral + options_.rigidity_frames : neutral;
}

void LayoutInitialiser::addFrame(const BlobFrame& blobs, const CandidateFrame& candidates) {
  if (frames_.size() >= framesWanted()) return;
  frames_.push_back({blobs, candidates});
}

MarkerLayout LayoutInitialiser::run(LayoutInitReport* report_out) const {
  LayoutInitReport report;
  const LayoutInitOptions& o = options_;
  const bool from_scan = !first_frame_markers_.markers.empty();
  const std::size_t neutral = from_scan ? 1 : static_cast<std::size_t>(o.auto_init.frames);
  report.frames = frames_.size();
  if (frames_.size() < neutral) {
    throw InitialisationError("the clip has " + std::to_string(frames_.size()) + " frames; initialisation needs " +
                              std::to_string(neutral) + " frames of a neutral face with slow head motion at its start");
  }
  report.neutral_frames = neutral;
  for (const Blob& b : frames_.front().blobs.blobs) report.first_frame_blobs += b.view == View::Frontal;

  MarkerLayout head_layout;
  if (o.head_source == HeadMarkerSource::Layout && from_scan) {
    throw InitialisationError(
        "a layout's head markers cannot be matched to a scan's markers: designate the head "
        "markers by colour, by pixels or automatically");
  }
  if (o.head_source == HeadMarkerSource::Layout) {
    for (const MarkerSpec& s : o.head_layout.markers) {
      if (s.head_marker) head_layout.markers.push_back(s);
    }
    head_layout.frame_id = o.head_layout.frame_id;
  } else {
    MarkerLayout all;
    std::vector<Eigen::Isometry3d> motion(std::max<std::size_t>(neutral, 2), Eigen::Isometry3d::Identity());
    if (from_scan) {
      all = first_frame_markers_;
    } else {
      // A. Every marker's first-frame position, the face taken as rigid while neutral.
      std::vector<Eigen::Vector3d> reference;
      std::vector<std::uint8_t> reference_colour;
      for (const Candidate& c : frames_.front().candidates.candidates) {
        if (!c.position.allFinite()) continue;
        reference.push_back(c.position);
        reference_colour.push_back(c.colour_class);
      }
      for (std::size_t k = 1; k < neutral; ++k) {
        Eigen::Isometry3d predicted = motion[k - 1];
        if (k >= 2) predicted = motion[k - 1] * motion[k - 2].inverse() * motion[k - 1];
        if (!fitRigidMotion(reference, reference_colour, frames_[k].candidates, o.motion_gate, predicted)) {
          throw InitialisationError("lost the face at frame " + std::to_string(k) +
                                    " of the neutral frames (fewer than 4 of the first frame's markers within " +
                                    mm(o.motion_gate) +
                                    " of where its motion put them): move the head more slowly, or "
                                    "check the rig and colours files");
        }
        motion[k] = predicted;
      }
      AutoInitParams first_params = o.auto_init;
      AutoInitialiser first(first_params);
      for (std::size_t k = 0; k < neutral; ++k) {
        first.addFrame(toHeadFrame(frames_[k].candidates, motion[k]));
      }
      try {
        all = first.layout();
      } catch (const std::exception& e) {
        throw InitialisationError(std::string(e.what()) + ": check that a face is in view and the rig and colours files");
      }
      report.neutral_motion = motion;
    }
    report.first_frame_markers = all;

    // B. Head markers.
    std::vector<int> head;  // indices into all.markers
    std::vector<Eigen::Vector3d> points;
    for (const MarkerSpec& s : all.markers) points.push_back(s.neutral_position);
    if (o.head_source == HeadMarkerSource::Colour) {
      for (std::size_t i = 0; i < all.markers.size(); ++i) {
        if (all.markers[i].colour_class == o.head_colour) head.push_back(static_cast<int>(i));
      }
    } else if (o.head_source == HeadMarkerSource::Pixels) {
      for (const Eigen::Vector2d& px : o.head_pixels) {
        int best = -1;
        double best_d = o.pixel_tolerance;
        for (std::size_t i = 0; i < points.size(); ++i) {
          if (points[i].z() <= 0.0) continue;
          const double d = (rig_.camera.project(points[i]) - px).norm();
          if (d <= best_d && std::find(head.begin(), head.end(), static_cast<int>(i)) == head.end()) {
            best_d = d, best = static_cast<int>(i);
          }
        }
        if (best < 0) {
          char text[160];
          std::snprintf(text, sizeof(text), "no marker found in the first frame within %.1f px of the pixel (%.1f, %.1f)",
                        o.pixel_tolerance, px.x(), px.y());
          throw InitialisationError(std::string(text) +
                                    ": give the frontal-view pixel of a marker seen directly and in a mirror (see the "
                                    "first-frame picture, --image) or use --pick");
        }
        head.push_back(best);
      }
    } else {
      head = automaticHeadMarkers(all, neutral, motion[motion.size() - 2], motion.back(), report);
    }
    if (static_cast<int>(head.size()) < o.min_head_markers) {
      throw InitialisationError("only " + std::to_string(head.size()) + " head-marker candidates found (need at least " +
                                std::to_string(o.min_head_markers) + "): " +
                                (o.head_source == HeadMarkerSource::Colour
                                     ? "check the head markers' colour class and that they are seen directly and in a mirror"
                                 : o.head_source == HeadMarkerSource::Pixels ? "designate more of them"
                                                                             : kHeadAdvice));
    }
    std::vector<Eigen::Vector3d> head_points;
    for (const int i : head) head_points.push_back(points[i]);
    report.head_spread = spreadAcrossMainAxis(head_points);
    if (report.head_spread < o.min_head_spread) {
      throw InitialisationError("the " + std::to_string(head.size()) + " head markers lie (nearly) on a line (" +
                                mm(report.head_spread) + " across it, need " + mm(o.min_head_spread) +
                                "): the head pose needs head markers spread over the head, not in a row; " +
                                (o.head_source == HeadMarkerSource::Automatic ? kHeadAdvice : "designate others"));
    }
    // The head frame: the first frame's camera axes, its origin at the head markers' centroid.
    Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
    for (const auto& p : head_points) centroid += p;
    centroid /= static_cast<double>(head_points.size());
    report.camera_from_head = Eigen::Isometry3d::Identity();
    report.camera_from_head.translation() = centroid;
    head_layout.frame_id = "head";
    for (std::size_t h = 0; h < head.size(); ++h) {
      MarkerSpec s = all.markers[head[h]];
      s.id = static_cast<std::uint32_t>(h);
      s.name = "head" + std::to_string(h);
      s.head_marker = true;
      s.neutral_position = head_points[h] - centroid;
      head_layout.markers.push_back(s);
    }
    if (from_scan) {
      // The scan's markers are the layout: head markers first, then the others in the head frame.
      MarkerLayout layout = head_layout;
      std::uint32_t next_id = std::max<std::uint32_t>(o.auto_init.first_id, static_cast<std::uint32_t>(head.size()));
      for (std::size_t i = 0; i < all.markers.size(); ++i) {
        if (std::find(head.begin(), head.end(), static_cast<int>(i)) != head.end()) continue;
        MarkerSpec s = all.markers[i];
        s.id = next_id++;
        char name[32];
        std::snprintf(name, sizeof(name), "m%03u", static_cast<unsigned>(s.id - o.auto_init.first_id));
        s.name = name;
        s.head_marker = false;
        s.neutral_position -= centroid;
        layout.markers.push_back(s);
      }
      report.markers = layout.markers.size();
      report.head_markers = head.size();
      for (const MarkerSpec& s : head_layout.markers) report.head_ids.push_back(s.id);
      if (report_out) *report_out = report;
      return layout;
    }
  }

  // C. The paper's initialisation with those head markers over the neutral frames.
  if (head_layout.markers.size() < 3) {
    throw InitialisationError("the head layout has " + std::to_string(head_layout.markers.size()) +
                              " head markers; the head pose needs at least 3");
  }
  HeadPoseParams head_params = o.head_pose;
  head_params.min_markers_acquire = std::min<int>(head_params.min_markers_acquire, static_cast<int>(head_layout.markers.size()));
  HeadPoseEstimator head_pose(head_layout, head_params);
  std::vector<CandidateFrame> head_frames;
  std::vector<std::size_t> head_frame_source;
  bool first_pose = true;
  for (std::size_t k = 0; k < neutral; ++k) {
    const HeadPoseEstimate h = head_pose.process(frames_[k].candidates);
    if (h.status == HeadPoseStatus::Lost) continue;
    if (first_pose && o.head_source == HeadMarkerSource::Layout) report.camera_from_head = h.pose;
    first_pose = false;
    head_frames.push_back(toHeadFrame(frames_[k].candidates, h.pose));
    head_frame_source.push_back(k);
  }
  if (head_frames.size() < 0.8 * neutral) {
    throw InitialisationError("the head pose was found in only " + std::to_string(head_frames.size()) + " of the " +
                              std::to_string(neutral) +
                              " neutral frames: the head markers must be seen directly and in "
                              "a mirror (at least " +
                              std::to_string(head_params.min_markers_acquire) + " of them)");
  }
  AutoInitParams params = o.auto_init;
  params.frames = static_cast<int>(head_frames.size());
  params.first_id = std::max<std::uint32_t>(params.first_id, static_cast<std::uint32_t>(head_layout.markers.size()));
  AutoInitSequence sequence(params, head_layout);
  AutoInitSequence::Step step = AutoInitSequence::Step::Collecting;
  for (const CandidateFrame& f : head_frames) step = sequence.addFrame(f);
  if (step != AutoInitSequence::Step::Done) {
    throw InitialisationError(sequence.error() + ": check that a face is in view and the rig and colours files");
  }
  MarkerLayout layout = sequence.layout();
  if (o.head_source == HeadMarkerSource::Colour) {
    // The class is the head markers' own: one that step A missed (or merged away) but the head
    // frame's clustering found is a head marker too.
    for (MarkerSpec& s : layout.markers) s.head_marker = s.head_marker || s.colour_class == o.head_colour;
  }
  if (o.head_source == HeadMarkerSource::Automatic && report.neutral_motion.size() >= 2) {
    // Likewise a marker that step A missed (one seen in a mirror only now and then, say) but the
    // head frame's clustering found: the rigid set over every marker of the layout takes it in.
    MarkerLayout first_frame = layout;
    for (MarkerSpec& s : first_frame.markers) s.neutral_position = report.camera_from_head * s.neutral_position;
    LayoutInitReport again;
    std::vector<int> rigid;
    try {
      rigid = automaticHeadMarkers(first_frame, neutral, report.neutral_motion[report.neutral_motion.size() - 2],
                                   report.neutral_motion.back(), again);
    } catch (const InitialisationError&) {
      rigid.clear();  // the first search's head markers stand
    }
    std::size_t kept = 0;
    for (const int i : rigid) kept += layout.markers[i].head_marker;
    // Only the same rigid body adds to them: a set that keeps most of the head markers found.
    if (2 * kept >= head_layout.markers.size()) {
      for (const int i : rigid) layout.markers[i].head_marker = true;
      report.head_rigidity = again.head_rigidity;
    }
  }
  report.stats = sequence.stats();
  report.markers = layout.markers.size();
  for (const MarkerSpec& s : layout.markers) {
    if (s.head_marker) report.head_ids.push_back(s.id);
  }
  report.head_markers = report.head_ids.size();
  if (o.head_source == HeadMarkerSource::Automatic && report.head_markers > 4u * static_cast<std::size_t>(o.min_head_markers)) {
    // Skin that did not move while watched is rigid with the head too: the set holds it.
    report.warnings.push_back(std::to_string(report.head_markers) + " markers stayed rigid together over the " +
                              std::to_string(report.watched_frames) +
                              " frames watched: facial markers that did not move are among the head markers; watch more "
                              "of a moving face (more frames), or " +
                              std::string(kHeadAdvice));
  }

  // Views per marker, suspected ghosts and the neutral check over the neutral frames.
  const double radius = o.auto_init.cluster_radius;
  report.views.resize(layout.markers.size());
  std::vector<int> shared(layout.markers.size(), 0);
  std::vector<int> head_index;  // layout indices of the head markers
  for (std::size_t i = 0; i < layout.markers.size(); ++i) {
    if (layout.markers[i].head_marker) head_index.push_back(static_cast<int>(i));
  }
  std::vector<std::vector<Eigen::Vector3d>> head_seen;  // per frame, per head marker (NaN: not found)
  double unexplained_sum = 0.0;
  std::size_t unexplained_frames = 0;
  for (std::size_t f = 0; f < head_frames.size(); ++f) {
    const CandidateFrame& frame = head_frames[f];
    const BlobFrame& blobs = frames_[head_frame_source[f]].blobs;
    const std::vector<std::vector<int>> colours = byColour(frame);
    std::vector<int> frontal_of(layout.markers.size(), -1);
    for (std::size_t i = 0; i < layout.markers.size(); ++i) {
      const MarkerSpec& s = layout.markers[i];
      const int c = nearestOfColour(frame, colours, s.colour_class, s.neutral_position, radius);
      if (c < 0) continue;
      const Candidate& cand = frame.candidates[c];
      InitMarkerViews& v = report.views[i];
      ++v.frames;
      v.left += (cand.mirrors & kMirrorLeftBit) != 0;
      v.right += (cand.mirrors & kMirrorRightBit) != 0;
      v.both += (cand.mirrors & (kMirrorLeftBit | kMirrorRightBit)) == (kMirrorLeftBit | kMirrorRightBit);
      frontal_of[i] = cand.frontal_blob;
    }
    head_seen.emplace_back(head_index.size(), Eigen::Vector3d::Constant(NAN));
    for (std::size_t h = 0; h < head_index.size(); ++h) {
      const MarkerSpec& s = layout.markers[head_index[h]];
      const int c = nearestOfColour(frame, colours, s.colour_class, s.neutral_position, radius);
      if (c >= 0) head_seen.back()[h] = frame.candidates[c].position;
    }
    std::vector<int> users(blobs.blobs.size(), 0);
    for (const int b : frontal_of) {
      if (b >= 0 && b < static_cast<int>(users.size())) ++users[b];
    }
    for (std::size_t i = 0; i < layout.markers.size(); ++i) {
      if (frontal_of[i] >= 0 && frontal_of[i] < static_cast<int>(users.size()) && users[frontal_of[i]] > 1) ++shared[i];
    }
    // A frontal blob with a mirror partner that no marker explains: a marker that moved (or one
    // seen too rarely to be found).
    std::vector<std::uint8_t> has_candidate(blobs.blobs.size(), 0), explained(blobs.blobs.size(), 0);
    for (const Candidate& cand : frame.candidates) {
      if (cand.frontal_blob < 0 || cand.frontal_blob >= static_cast<int>(blobs.blobs.size())) continue;
      has_candidate[cand.frontal_blob] = 1;
      for (const MarkerSpec& s : layout.markers) {
        if (s.colour_class == cand.colour_class && (s.neutral_position - cand.position).norm() <= 2.0 * radius) {
          explained[cand.frontal_blob] = 1;
          break;
        }
      }
    }
    std::size_t with = 0, without = 0;
    for (std::size_t b = 0; b < blobs.blobs.size(); ++b) {
      if (!has_candidate[b]) continue;
      ++with;
      without += !explained[b];
    }
    if (with > 0) {
      unexplained_sum += static_cast<double>(without) / static_cast<double>(with);
      ++unexplained_frames;
    }
  }
  for (std::size_t i = 0; i < layout.markers.size(); ++i) {
    report.views[i].id = layout.markers[i].id;
    report.views[i].suspected_ghost = report.views[i].frames > 0 && shared[i] > report.views[i].frames / 2;
    report.suspected_ghosts += report.views[i].suspected_ghost;
  }
  if (o.head_source != HeadMarkerSource::Automatic) {
    for (std::size_t a = 0; a < head_index.size(); ++a) {
      for (std::size_t b = a + 1; b < head_index.size(); ++b) {
        const double d0 =
            (layout.markers[head_index[a]].neutral_position - layout.markers[head_index[b]].neutral_position).norm();
        std::vector<double> dev;
        for (const auto& f : head_seen) {
          if (f[a].allFinite() && f[b].allFinite()) dev.push_back(std::abs((f[a] - f[b]).norm() - d0));
        }
        if (!dev.empty()) report.head_rigidity = std::max(report.head_rigidity, percentile(dev, 0.9));
      }
    }
  }
  report.unexplained = unexplained_frames > 0 ? unexplained_sum / static_cast<double>(unexplained_frames) : 0.0;
  if (report.unexplained > o.max_unexplained) {
    const std::string what = "the face moved during the neutral frames: " + percent(report.unexplained) +
                             " of the frontal markers seen in a mirror match no marker that stayed put (at most " +
                             percent(o.max_unexplained) + " for a neutral face)";
    if (!o.accept_motion) {
      throw InitialisationError(what + ": record a start of " + std::to_string(neutral) +
                                " frames with a neutral face and only slow head motion (right-up, right-down, left-up, "
                                "left-down), or accept the loss (--accept-motion)");
    }
    report.warnings.push_back(what + "; the markers that moved are missing from the layout");
  }
  if (report_out) *report_out = report;
  return layout;
}

// ---- LayoutInitSequence -------------------------------------------------------------------------

LayoutInitSequence::LayoutInitSequence(const RigConfig& rig, const LayoutInitOptions& options) : rig_(rig), options_(options) {
  validateLayoutInitOptions(options_);
}

std::size_t LayoutInitSequence::framesNeeded() const { return LayoutInitialiser(rig_, options_).framesWanted(); }

std::string LayoutInitSequence::progress() const {
  const std::size_t neutral = static_cast<std::size_t>(options_.auto_init.frames);
  const std::size_t k = frames();
  if (k < neutral || options_.head_source != HeadMarkerSource::Automatic) {
    return "neutral frames: " + std::to_string(std::min(k, neutral)) + " of " + std::to_string(neutral);
  }
  return "frames watched for the rigid head markers: " + std::to_string(k - neutral) + " of " +
         std::to_string(options_.rigidity_frames);
}

LayoutInitSequence::Step LayoutInitSequence::addFrame(const BlobFrame& blobs, const CandidateFrame& candidates) {
  return attempts_.addFrame([&] { return std::make_unique<LayoutInitialiser>(rig_, options_); },
                            [&](LayoutInitialiser& initialiser) { initialiser.addFrame(blobs, candidates); },
                            [&](const LayoutInitialiser& initialiser) {
                              LayoutInitReport report;
                              MarkerLayout layout = initialiser.run(&report);
                              first_stamp_ = initialiser.firstCandidates().stamp;
                              layout_ = std::move(layout);
                              report_ = std::move(report);
                            });
}

bool useHeadColourOf(const std::string& colours_path, LayoutInitOptions& options) {
  const int head_colour = loadHeadColour(colours_path);
  if (head_colour < 0) return false;
  options.head_source = HeadMarkerSource::Colour;
  options.head_colour = head_colour;
  return true;
}

std::vector<int> LayoutInitialiser::automaticHeadMarkers(const MarkerLayout& all, std::size_t start,
                                                         const Eigen::Isometry3d& before_start,
                                                         const Eigen::Isometry3d& last_before_start,
                                                         LayoutInitReport& report) const {
  const LayoutInitOptions& o = options_;
  const std::size_t neutral = start;
  const std::size_t watched = frames_.size() > neutral ? std::min<std::size_t>(frames_.size() - neutral, o.rigidity_frames) : 0;
  report.watched_frames = watched;
  if (watched < 10) {
    throw InitialisationError(
        "the clip ends with the neutral frames: finding the head markers automatically needs "
        "frames after them in which the face moves; " +
        std::string(kHeadAdvice));
  }
  std::vector<Eigen::Vector3d> points;
  std::vector<std::uint8_t> colours;
  for (const MarkerSpec& s : all.markers) {
    points.push_back(s.neutral_position);
    colours.push_back(s.colour_class);
  }
  const std::size_t n = points.size();
  // Each marker followed along the dominant rigid motion: its nearest same-colour candidate.
  std::vector<std::vector<Eigen::Vector3d>> seen(watched, std::vector<Eigen::Vector3d>(n, Eigen::Vector3d::Constant(NAN)));
  Eigen::Isometry3d before = before_start, last = last_before_start;
  for (std::size_t w = 0; w < watched; ++w) {
    const CandidateFrame& frame = frames_[neutral + w].candidates;
    Eigen::Isometry3d pose = last * before.inverse() * last;
    if (!fitRigidMotion(points, colours, frame, o.motion_gate, pose)) pose = last;
    const std::vector<std::vector<int>> by_colour = byColour(frame);
    for (std::size_t i = 0; i < n; ++i) {
      const int c = nearestOfColour(frame, by_colour, colours[i], pose * points[i], o.motion_gate);
      if (c >= 0) seen[w][i] = frame.candidates[c].position;
    }
    before = last;
    last = pose;
  }
  std::vector<int> nodes;
  for (std::size_t i = 0; i < n; ++i) {
    std::size_t count = 0;
    for (std::size_t w = 0; w < watched; ++w) count += seen[w][i].allFinite();
    if (count >= o.rigidity_min_seen * watched) nodes.push_back(static_cast<int>(i));
  }
  const std::size_t m = nodes.size();
  std::vector<std::vector<double>> change(m, std::vector<double>(m, 0.0));
  std::vector<std::vector<bool>> rigid(m, std::vector<bool>(m, false));
  // A pair's change of distance, frame by frame, as the median over rigidity_smoothing frames:
  // triangulation noise and a frame or two of a wrong candidate (a marker out of a mirror's view
  // followed to a ghost) drop out, a face's motion (which lasts longer) stays.
  std::vector<double> signed_change(watched), dev, window;
  for (std::size_t a = 0; a < m; ++a) {
    for (std::size_t b = a + 1; b < m; ++b) {
      const int i = nodes[a], j = nodes[b];
      const double d0 = (points[i] - points[j]).norm();
      for (std::size_t w = 0; w < watched; ++w) {
        const bool both = seen[w][i].allFinite() && seen[w][j].allFinite();
        signed_change[w] = both ? (seen[w][i] - seen[w][j]).norm() - d0 : NAN;
      }
      const double q = smoothedPercentile(signed_change, o.rigidity_smoothing, o.rigidity_percentile,
                                          o.rigidity_min_seen * watched * 0.5, dev, window);
      change[a][b] = change[b][a] = q;
      rigid[a][b] = rigid[b][a] = q <= o.rigidity_tolerance;
    }
  }
  const std::vector<int> clique = largestClique(rigid, [&](const std::vector<int>& set) {
    if (static_cast<int>(set.size()) < o.min_head_markers) return false;
    std::vector<Eigen::Vector3d> p;
    for (const int a : set) p.push_back(points[nodes[a]]);
    return spreadAcrossMainAxis(p) >= o.min_head_spread;
  });
  if (clique.size() > m / 2 && m >= 2 * static_cast<std::size_t>(o.min_head_markers)) {
    throw InitialisationError("the face did not move after the neutral frames (" + std::to_string(clique.size()) + " of " +
                              std::to_string(m) +
                              " markers stayed rigid together), so head markers cannot be "
                              "told from facial ones: give a clip whose face moves after its neutral start, or " +
                              std::string(kHeadAdvice));
  }
  // A distance only sees motion along the pair: skin that moved across every pair but one stays in
  // the clique, and pushes out the marker of that pair, a head marker as likely as not. So the set
  // is chosen again, marker by marker from the one that moved least relative to the set's rigid
  // motion, each one taken only when it is rigid with those taken before it; then again from that
  // set's motion, until the set stays the same.
  const std::vector<int> refined = [&] {
    std::vector<int> set = clique;
    for (int round = 0; round < 4; ++round) {
      const std::vector<double> moved = motionAgainstSet(seen, points, nodes, set, o.rigidity_smoothing, o.rigidity_percentile,
                                                         0.5 * o.rigidity_min_seen * static_cast<double>(watched));
      std::vector<int> order;
      for (std::size_t a = 0; a < m; ++a) {
        if (moved[a] <= o.rigidity_tolerance) order.push_back(static_cast<int>(a));
      }
      std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return moved[a] < moved[b]; });
      std::vector<int> next;
      for (const int a : order) {
        bool with_all = true;
        for (const int b : next) with_all = with_all && rigid[a][b];
        if (with_all) next.push_back(a);
      }
      if (static_cast<int>(next.size()) < o.min_head_markers) break;
      std::vector<Eigen::Vector3d> p;
      for (const int a : next) p.push_back(points[nodes[a]]);
      if (spreadAcrossMainAxis(p) < o.min_head_spread) break;
      std::sort(next.begin(), next.end());
      std::vector<int> sorted_set = set;
      std::sort(sorted_set.begin(), sorted_set.end());
      if (next == sorted_set) break;
      set = next;
    }
    return set;
  }();
  std::vector<int> head;
  double worst = 0.0;
  for (const int a : refined) {
    head.push_back(nodes[a]);
    for (const int b : refined) {
      if (a != b) worst = std::max(worst, change[a][b]);
    }
  }
  report.head_rigidity = worst;
  return head;
}

}  // namespace core
}  // namespace mirror_mocap
