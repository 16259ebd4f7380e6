// evaluate_init: how well a layout is initialised from footage (core::LayoutInitialiser, as
// init_layout runs it), and how the rest of the clip is tracked with it. Prints figures.
//   - simulated clips with seeds other than the built-in one, a 3 s neutral start (the paper's four
//     slow head moves) and then talking with head motion: head markers found automatically and by
//     their own colour; from a scan with 1 mm noise and 6 pairs (first-frame correspondences);
//   - the rendered clip of ../shared (when present): head markers found automatically and by
//     their first-frame pixels; its start is not neutral.
// Figures: head markers found (true ones among them); markers seen frontally and in a mirror in
// >= 80 % of the neutral frames, and of those the share recovered within 1.5 mm; ghosts (found
// markers with no true marker within 1.5 mm); then tracking the rest of the clip: identity swaps
// and the RMS error of TRACKED markers.
// --misses lists, per clip and way, the true markers seen enough but not recovered and the true head
// markers not found as head markers (with how often they were seen and the nearest found marker).
// --seconds sets the simulated clips' length (8 s; --quick 6 s), --watch-frames the frames watched
// and --rigidity the tolerance (metres) at --rigidity-percentile for automatic head markers (the
// options' defaults),
// --automatic-only skips the other ways.
//   evaluate_init [--seeds 2,3] [--quick] [--misses] [--seconds S] [--watch-frames N] [--rigidity M]
//                 [--rigidity-percentile Q] [--automatic-only]   (evaluate_init --help lists them)
#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <iostream>
#include <limits>
#include <map>
#include <string>
#include <vector>

#include "../test/unit/rendered_truth.h"
#include "mirror_mocap/core/layout_init.h"
#include "mirror_mocap/core/pipeline.h"
#include "mirror_mocap/core/rigid_transform.h"
#include "mirror_mocap/core/scan_registration.h"
#include "mirror_mocap/sim/face_scan.h"
#include "mirror_mocap/sim/sim_data.h"
#include "mirror_mocap/sim/simulator.h"
#include "../src/tools/tool_main.h"

using namespace mirror_mocap;

namespace {

constexpr double kMatch = 0.0015;  // m: a found marker to its true one
bool g_misses = false;             // --misses
bool g_automatic_only = false;     // --automatic-only: the simulated clips' automatic head markers only

struct ClipTruth {
  std::vector<bool> head;
  std::vector<int> colour;
  std::vector<std::vector<Eigen::Vector3d>> positions;  // per frame, camera frame
  std::vector<std::vector<std::array<bool, 3>>> visible;
};

struct Clip {
  std::string name;
  core::PipelineConfig config;
  std::function<cv::Mat(std::size_t)> image;
  std::size_t frames = 0;
  double fps = 29.97;
  ClipTruth truth;
};

struct Figures {
  int head_true = 0, head_found = 0, head_true_found = 0;
  int head_recoverable = 0, head_recoverable_found = 0;  // true head markers seen enough to be found
  int facial_as_head = 0;                                // found head markers matched to a true facial marker
  int facial_rigid_watched = 0;  // true facial markers that stayed within the rigidity tolerance of the head (watched frames)
  std::size_t watched = 0;
  double rigidity_tolerance = 0.0;  // m
  std::size_t recoverable = 0, recovered = 0, found = 0, ghosts = 0;
  double layout_rms = 0.0, unexplained = 0.0, head_rigidity = 0.0;
  long tracked = 0, swaps = 0;
  double tracked_rms = 0.0;
  std::string error;
};

// Found markers (camera frame at frame 0) to true ones: same colour, nearest within kMatch, once.
std::vector<int> matchToTruth(const std::vector<Eigen::Vector3d>& found, const std::vector<int>& found_colour,
                              const ClipTruth& truth, double* sq_sum) {
  std::vector<int> truth_of(found.size(), -1);
  std::vector<bool> taken(truth.head.size(), false);
  struct Pair {
    double d;
    std::size_t f, t;
  };
  std::vector<Pair> pairs;
  for (std::size_t f = 0; f < found.size(); ++f) {
    for (std::size_t t = 0; t < truth.head.size(); ++t) {
      const double d = (found[f] - truth.positions[0][t]).norm();
      if (d <= kMatch && truth.colour[t] == found_colour[f]) pairs.push_back({d, f, t});
    }
  }
  std::sort(pairs.begin(), pairs.end(), [](const Pair& a, const Pair& b) { return a.d < b.d; });
  *sq_sum = 0.0;
  for (const Pair& p : pairs) {
    if (truth_of[p.f] >= 0 || taken[p.t]) continue;
    truth_of[p.f] = static_cast<int>(p.t);
    taken[p.t] = true;
    *sq_sum += p.d * p.d;
  }
  return truth_of;
}

// Per true marker: its largest displacement relative to the head (the true head markers' rigid
// motion from frame 0) over frames [from, to).
std::vector<double> motionRelativeToHead(const ClipTruth& truth, std::size_t from, std::size_t to) {
  std::vector<double> largest(truth.head.size(), 0.0);
  std::vector<Eigen::Vector3d> head0;
  for (std::size_t t = 0; t < truth.head.size(); ++t) {
    if (truth.head[t]) head0.push_back(truth.positions[0][t]);
  }
  for (std::size_t k = from; k < std::min(to, truth.positions.size()); ++k) {
    std::vector<Eigen::Vector3d> head_k;
    for (std::size_t t = 0; t < truth.head.size(); ++t) {
      if (truth.head[t]) head_k.push_back(truth.positions[k][t]);
    }
    const core::RigidFit fit = core::fitRigidTransform(head0, head_k);
    if (!fit.ok) continue;
    const Eigen::Isometry3d pose = fit.isometry();
    for (std::size_t t = 0; t < truth.head.size(); ++t) {
      largest[t] = std::max(largest[t], (truth.positions[k][t] - pose * truth.positions[0][t]).norm());
    }
  }
  return largest;
}

Figures evaluate(const Clip& clip, const core::LayoutInitOptions& options, const core::ScanMesh* scan = nullptr,
                 const std::vector<core::ScanPair>* pairs = nullptr, double* scan_right = nullptr,
                 std::size_t* scan_total = nullptr) {
  Figures fig;
  core::LayoutInitialiser init(clip.config, options);
  core::ScanResult scan_result;
  for (std::size_t k = 0; k < clip.frames && !init.ready(); ++k) {
    init.addImage(clip.image(k), core::PixelFormat::Bgr8, k / clip.fps, static_cast<std::uint32_t>(k));
    if (k == 0 && scan) {
      try {
        scan_result = core::markersFromScan(*scan, *pairs, clip.config.rig, init.firstBlobs(), init.firstCandidates());
      } catch (const std::exception& e) {
        fig.error = e.what();
        return fig;
      }
      init.setFirstFrameMarkers(scan_result.markers);
      // A correspondence is right when the frontal and mirror blobs are images of one true marker.
      std::size_t right = 0;
      const core::BlobFrame& blobs = init.firstBlobs();
      for (std::size_t m = 0; m < scan_result.blobs.size(); ++m) {
        int id = -2;
        bool ok = true;
        for (int v = 0; v < 3; ++v) {
          const int b = scan_result.blobs[m][v];
          if (b < 0) continue;
          int nearest = -1;
          double best = 2.0;  // px
          for (std::size_t t = 0; t < clip.truth.head.size(); ++t) {
            if (!clip.truth.visible[0][t][v]) continue;
            Eigen::Vector3d x = clip.truth.positions[0][t];
            if (v > 0) x = clip.config.rig.mirror(static_cast<core::View>(v)).reflectPoint(x);
            const double d = (clip.config.rig.camera.project(x) - Eigen::Vector2d(blobs.blobs[b].x, blobs.blobs[b].y)).norm();
            if (d < best) best = d, nearest = static_cast<int>(t);
          }
          if (id == -2) id = nearest;
          ok = ok && nearest >= 0 && nearest == id;
        }
        right += ok;
      }
      *scan_right = static_cast<double>(right);
      *scan_total = scan_result.blobs.size();
    }
  }
  core::LayoutInitReport report;
  core::MarkerLayout layout;
  try {
    layout = init.run(&report);
  } catch (const std::exception& e) {
    fig.error = e.what();
    return fig;
  }
  fig.unexplained = report.unexplained;
  fig.head_rigidity = report.head_rigidity;
  const std::size_t neutral = report.neutral_frames;
  std::vector<Eigen::Vector3d> found;
  std::vector<int> found_colour;
  for (const core::MarkerSpec& s : layout.markers) {
    found.push_back(report.camera_from_head * s.neutral_position);
    found_colour.push_back(s.colour_class);
  }
  double sq = 0.0;
  const std::vector<int> truth_of = matchToTruth(found, found_colour, clip.truth, &sq);
  for (std::size_t t = 0; t < clip.truth.head.size(); ++t) fig.head_true += clip.truth.head[t];
  std::vector<bool> recovered(clip.truth.head.size(), false);
  for (std::size_t f = 0; f < layout.markers.size(); ++f) {
    const bool head = layout.markers[f].head_marker;
    fig.head_found += head;
    if (truth_of[f] >= 0) {
      recovered[truth_of[f]] = true;
      fig.head_true_found += head && clip.truth.head[truth_of[f]];
    } else {
      // A ghost: no true marker of any colour near.
      bool near = false;
      for (const auto& x : clip.truth.positions[0]) near = near || (x - found[f]).norm() <= kMatch;
      fig.ghosts += !near;
    }
  }
  fig.found = layout.markers.size();
  fig.watched = report.watched_frames;
  for (std::size_t f = 0; f < layout.markers.size(); ++f) {
    fig.facial_as_head += layout.markers[f].head_marker && truth_of[f] >= 0 && !clip.truth.head[truth_of[f]];
  }
  // The truth's ceiling for the automatic search: facial markers that moved no more than 0.5 mm
  // relative to the head (the true head markers' rigid motion) over the frames it watched.
  const std::vector<double> head_motion = motionRelativeToHead(clip.truth, neutral, neutral + report.watched_frames);
  for (std::size_t t = 0; t < clip.truth.head.size(); ++t) {
    fig.facial_rigid_watched += !clip.truth.head[t] && head_motion[t] <= options.rigidity_tolerance;
  }
  fig.rigidity_tolerance = options.rigidity_tolerance;
  const std::size_t window = std::max<std::size_t>(neutral, 1);
  for (std::size_t t = 0; t < clip.truth.head.size(); ++t) {
    std::size_t seen = 0;
    for (std::size_t k = 0; k < window; ++k) {
      const auto& v = clip.truth.visible[k][t];
      seen += v[0] && (v[1] || v[2]);
    }
    if (seen >= 0.8 * window) {
      ++fig.recoverable;
      fig.recovered += recovered[t];
    }
    if (clip.truth.head[t] && seen >= 0.8 * window) {
      ++fig.head_recoverable;
      for (std::size_t f = 0; f < layout.markers.size(); ++f) {
        fig.head_recoverable_found += layout.markers[f].head_marker && truth_of[f] == static_cast<int>(t);
      }
    }
  }
  if (g_misses) {
    for (std::size_t t = 0; t < clip.truth.head.size(); ++t) {
      std::size_t seen = 0, left = 0, right = 0;
      for (std::size_t k = 0; k < window; ++k) {
        const auto& v = clip.truth.visible[k][t];
        seen += v[0] && (v[1] || v[2]);
        left += v[0] && v[1];
        right += v[0] && v[2];
      }
      bool found_head = false;
      for (std::size_t f = 0; f < layout.markers.size(); ++f) {
        found_head = found_head || (truth_of[f] == static_cast<int>(t) && layout.markers[f].head_marker);
      }
      const bool missed = seen >= 0.8 * window && !recovered[t];
      const bool head_missed = clip.truth.head[t] && !found_head;
      if (!missed && !head_missed) continue;
      int nearest = -1;
      double best = 1e9;
      for (std::size_t f = 0; f < found.size(); ++f) {
        const double d = (found[f] - clip.truth.positions[0][t]).norm();
        if (d < best) best = d, nearest = static_cast<int>(f);
      }
      std::printf(
          "[ miss ] %s: true marker %zu (%s, colour %d) %s: frontal+mirror in %zu of %zu neutral frames (left %zu, right %zu)",
          clip.name.c_str(), t, clip.truth.head[t] ? "head" : "facial", clip.truth.colour[t],
          missed ? "not recovered" : "recovered, not a head marker", seen, window, left, right);
      if (nearest >= 0) {
        std::printf("; nearest found %s (colour %d%s) at %.2f mm%s", layout.markers[nearest].name.c_str(),
                    layout.markers[nearest].colour_class, layout.markers[nearest].head_marker ? ", head" : "", 1e3 * best,
                    truth_of[nearest] >= 0 && truth_of[nearest] != static_cast<int>(t)
                        ? (" (matched to true " + std::to_string(truth_of[nearest]) + ")").c_str()
                        : "");
      }
      std::printf("\n");
    }
  }
  std::size_t matched = 0;
  for (const int t : truth_of) matched += t >= 0;
  fig.layout_rms = matched ? std::sqrt(sq / matched) : 0.0;

  // Track the whole clip with the found layout; count from the first frame after the neutral ones.
  core::PipelineConfig config = clip.config;
  config.layout = layout;
  core::Pipeline pipeline(config);
  std::map<std::size_t, int> nearer_run;
  double sq_tracked = 0.0;
  for (std::size_t k = 0; k < clip.frames; ++k) {
    const core::PipelineFrame& f =
        pipeline.process(clip.image(k), core::PixelFormat::Bgr8, k / clip.fps, static_cast<std::uint32_t>(k));
    if (k < neutral || f.head.status == core::HeadPoseStatus::Lost) continue;
    for (std::size_t i = 0; i < f.markers.markers.size(); ++i) {
      const core::MarkerState& m = f.markers.markers[i];
      const int own = truth_of[i];
      if (own < 0 || m.status == core::MarkerStatus::Lost || !m.position.allFinite()) continue;
      const Eigen::Vector3d x = f.head.pose * m.position;
      const double e = (x - clip.truth.positions[k][own]).norm();
      bool nearer_other = false;
      for (std::size_t j = 0; j < clip.truth.head.size() && !nearer_other; ++j) {
        nearer_other = static_cast<int>(j) != own && (x - clip.truth.positions[k][j]).norm() < e;
      }
      int& run = nearer_run[i];
      run = nearer_other ? run + 1 : 0;
      fig.swaps += run == 4;
      if (m.status == core::MarkerStatus::Tracked) {
        ++fig.tracked;
        sq_tracked += e * e;
      }
    }
  }
  fig.tracked_rms = fig.tracked ? std::sqrt(sq_tracked / fig.tracked) : 0.0;
  return fig;
}

void print(const std::string& clip, const std::string& how, const Figures& f) {
  if (!f.error.empty()) {
    std::printf("[ init ] %-28s %-22s no layout: %s\n", clip.c_str(), how.c_str(), f.error.c_str());
    return;
  }
  std::printf(
      "[ init ] %-28s %-22s head markers %d found, %d of %d true (%d of the %d seen in >= 80 %%), %d facial "
      "(%d facial markers within %.2f mm of the head over the %zu frames watched) | recovered %zu of %zu (%.1f "
      "%%) within 1.5 mm, "
      "layout RMS %.3f mm | ghosts %zu of %zu (%.2f %%) | unexplained %.1f %% | head rigidity %.3f mm | rest of clip: "
      "swaps %ld, TRACKED RMS %.3f mm (%ld samples)\n",
      clip.c_str(), how.c_str(), f.head_found, f.head_true_found, f.head_true, f.head_recoverable_found, f.head_recoverable,
      f.facial_as_head, f.facial_rigid_watched, 1e3 * f.rigidity_tolerance, f.watched, f.recovered, f.recoverable,
      f.recoverable ? 100.0 * f.recovered / f.recoverable : 0.0, 1e3 * f.layout_rms, f.ghosts, f.found,
      f.found ? 100.0 * f.ghosts / f.found : 0.0, 100.0 * f.unexplained, 1e3 * f.head_rigidity, f.swaps, 1e3 * f.tracked_rms,
      f.tracked);
}

Clip simulatedClip(std::uint32_t seed, int head_colour, double seconds, std::unique_ptr<sim::Simulator>* keep) {
  Clip clip;
  clip.config.rig = core::loadRig(MIRROR_MOCAP_SOURCE_DIR "/config/rig.yaml");
  clip.config.colours = core::loadColourClasses(MIRROR_MOCAP_SOURCE_DIR "/config/colours.yaml");
  sim::SimOptions o;
  o.seed = seed;
  o.neutral_start_s = 3.0;
  o.head_colour = head_colour;
  *keep = std::make_unique<sim::Simulator>(clip.config.rig, o);
  const sim::Simulator* simulator = keep->get();
  clip.fps = clip.config.rig.fps;
  clip.frames = static_cast<std::size_t>(std::floor(seconds * clip.fps));
  clip.name = "simulated seed " + std::to_string(seed) + (head_colour >= 0 ? " (head colour)" : "");
  const core::MarkerLayout& layout = simulator->layout();
  for (const core::MarkerSpec& s : layout.markers) {
    clip.truth.head.push_back(s.head_marker);
    clip.truth.colour.push_back(s.colour_class);
  }
  std::vector<cv::Mat> images(clip.frames);
  for (std::size_t k = 0; k < clip.frames; ++k) {
    const sim::FrameTruth t = simulator->truth(static_cast<std::uint32_t>(k));
    clip.truth.positions.push_back(t.positions);
    std::vector<std::array<bool, 3>> v;
    for (const auto& vis : t.visible) v.push_back({vis[0], vis[1], vis[2]});
    clip.truth.visible.push_back(v);
    simulator->render(t, images[k]);
  }
  clip.image = [images](std::size_t k) { return images[k]; };
  return clip;
}

int g_watch_frames = 0;     // --watch-frames; 0: the options' default
double g_rigidity = 0.0;    // --rigidity (m); 0: the options' default
double g_percentile = 0.0;  // --rigidity-percentile; 0: the options' default

core::LayoutInitOptions simulatedOptions(const Clip& clip) {
  core::LayoutInitOptions o;
  o.auto_init.frames = static_cast<int>(std::floor(3.0 * clip.fps));
  if (g_watch_frames > 0) o.rigidity_frames = g_watch_frames;
  if (g_rigidity > 0.0) o.rigidity_tolerance = g_rigidity;
  if (g_percentile > 0.0) o.rigidity_percentile = g_percentile;
  return o;
}

// The seeds of --seeds: a comma-separated list of whole numbers ("2,3").
std::vector<std::uint32_t> parseSeeds(const std::string& text) {
  std::vector<std::uint32_t> seeds;
  std::size_t start = 0;
  while (start <= text.size()) {
    const std::size_t comma = std::min(text.find(',', start), text.size());
    seeds.push_back(tools::number<std::uint32_t>("--seeds", text.substr(start, comma - start), 0u,
                                                 std::numeric_limits<std::uint32_t>::max()));
    start = comma + 1;
  }
  return seeds;
}

int run(int argc, char** argv) {
  std::string seed_list = "2,3";
  double seconds = 8.0;
  bool quick = false;
  namespace po = tools::po;
  po::options_description options = tools::optionGroup("Options");
  tools::addHelpOption(options);
  options.add_options()                                                                                      //
      ("seeds", po::value(&seed_list)->default_value(seed_list), "simulated clips' seeds, comma-separated")  //
      ("quick", po::bool_switch(&quick), "seed 2 only, 6 s")                                                 //
      ("misses", po::bool_switch(&g_misses), "list the true markers seen enough but not recovered")          //
      ("seconds", tools::withDefault(tools::inRange(&seconds, 4.0, 600.0), seconds),
       "simulated clips' length (s; the first 3 s are neutral)")  //
      ("watch-frames", tools::atLeast(&g_watch_frames, 1),
       "frames watched for automatic head markers (default: the options')")  //
      ("rigidity", tools::inRange(&g_rigidity, 1e-5, 0.05),
       "rigidity tolerance for automatic head markers (m; default: the options')")  //
      ("rigidity-percentile", tools::inRange(&g_percentile, 1.0, 100.0),
       "percentile the tolerance applies at (default: the options')")  //
      ("automatic-only", po::bool_switch(&g_automatic_only), "the simulated clips' automatic head markers only");
  const tools::CommandLine line = tools::parseCommandLine(tools::arguments(argc, argv), options);
  if (line.help) {
    std::cout << tools::helpText(
        "usage: evaluate_init [options]\nHow well a layout is initialised from footage, and "
        "how the rest of the clip is tracked with it.",
        options);
    return 0;
  }
  std::vector<std::uint32_t> seeds = parseSeeds(seed_list);
  if (quick) {
    if (line.given("seeds") || line.given("seconds")) throw tools::UsageError("--quick sets --seeds and --seconds");
    seeds = {2};
    seconds = 6.0;
  }
  sim::setDataDirectory(MIRROR_MOCAP_SOURCE_DIR "/data");
  for (const std::uint32_t seed : seeds) {
    std::unique_ptr<sim::Simulator> simulator;
    {
      const Clip clip = simulatedClip(seed, -1, seconds, &simulator);
      print(clip.name, "automatic", evaluate(clip, simulatedOptions(clip)));
    }
    if (g_automatic_only) continue;
    const int head_colour = 3;
    const Clip clip = simulatedClip(seed, head_colour, seconds, &simulator);
    core::LayoutInitOptions by_colour = simulatedOptions(clip);
    by_colour.head_source = core::HeadMarkerSource::Colour;
    by_colour.head_colour = head_colour;
    print(clip.name, "by colour", evaluate(clip, by_colour));
    // From a scan: 1 mm noise, 6 pairs; head markers by colour.
    sim::FaceScanOptions scan_options;
    scan_options.noise_sigma = 0.001;
    scan_options.num_pairs = 6;
    scan_options.seed = seed;
    const sim::FaceScan scan = sim::makeFaceScan(*simulator, scan_options);
    double right = 0.0;
    std::size_t total = 0;
    const Figures f = evaluate(clip, by_colour, &scan.mesh, &scan.pairs, &right, &total);
    std::printf("[ init ] %-28s %-22s first-frame correspondences right: %.0f of %zu (%.2f %%)\n", clip.name.c_str(),
                "scan 1 mm, 6 pairs", right, total, total ? 100.0 * right / total : 0.0);
    print(clip.name, "scan 1 mm, 6 pairs", f);
  }

  if (g_automatic_only) return 0;
  if (rendered_truth::clipPresent()) {
    const rendered_truth::Truth& t = rendered_truth::truth();
    Clip clip;
    clip.name = "rendered blender_jaw";
    clip.config.rig = core::loadRig(rendered_truth::fixtureDir() + "/rig.yaml");
    clip.config.colours = core::loadColourClasses(rendered_truth::fixtureDir() + "/colours.yaml");
    clip.frames = std::min(t.frames.size(), rendered_truth::frames().size());
    clip.fps = 29.97;
    for (const auto& m : t.markers) {
      clip.truth.head.push_back(m.head);
      clip.truth.colour.push_back(m.colour);
    }
    for (const auto& f : t.frames) {
      clip.truth.positions.push_back(f.markers);
      clip.truth.visible.push_back(f.visible);
    }
    clip.image = [](std::size_t k) { return rendered_truth::frames()[k]; };
    core::LayoutInitOptions automatic;  // 2 s of the clip as its "neutral" start, 3 s watched
    automatic.accept_motion = true;
    automatic.rigidity_frames = 90;
    print(clip.name, "automatic", evaluate(clip, automatic));
    core::LayoutInitOptions picked = automatic;
    picked.head_source = core::HeadMarkerSource::Pixels;
    for (std::size_t i = 0; i < t.markers.size(); ++i) {
      if (t.markers[i].head && t.frames[0].visible[i][0])
        picked.head_pixels.push_back(rendered_truth::projectInView(t, t.frames[0].markers[i], 0));
    }
    print(clip.name, "picked (--head-pixels)", evaluate(clip, picked));
    core::LayoutInitOptions strict = picked;
    strict.accept_motion = false;
    print(clip.name, "picked, neutral check on", evaluate(clip, strict));
  } else {
    std::printf("[ init ] rendered clip: skipped (%s)\n", rendered_truth::kClipMissing);
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  return tools::runReportingErrors("evaluate_init", [&] { return run(argc, argv); });
}
