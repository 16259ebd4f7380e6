// simulate: renders a clip of the simulated mirror rig with exact ground truth into a bag.
//
//   rosrun mirror_mocap simulate --out clip.bag [--frames N] [--markers N] [--motion file.csv] ...
//
// Topics (all at the camera rate, one stamp per frame): /camera/image_raw (bgr8),
// /camera/camera_info, /ground_truth/markers (MarkerArray, camera frame), /ground_truth/blobs
// (Blobs with marker_id), /tf (camera frame -> head_truth).
#include <cv_bridge/cv_bridge.h>
#include <rosbag/bag.h>
#include <ros/time.h>
#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/Image.h>
#include <tf2_msgs/TFMessage.h>

#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

#include "mirror_mocap/Blendshapes.h"
#include "mirror_mocap/Blobs.h"
#include "mirror_mocap/MarkerArray.h"
#include "mirror_mocap/core/marker_layout.h"
#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/ros/conversions.h"
#include "mirror_mocap/ros/package_paths.h"
#include "mirror_mocap/sim/simulator.h"

using namespace mirror_mocap;

namespace {

const char* kUsage = R"(usage: simulate --out clip.bag [options]

Renders the simulated Mirror MoCap rig (a face with dense markers seen directly and in two
mirrors) with exact ground truth, and writes it into a bag at the camera rate:
  /camera/image_raw        sensor_msgs/Image (bgr8, frame_id = the rig's camera frame)
  /camera/camera_info      sensor_msgs/CameraInfo
  /ground_truth/markers    mirror_mocap/MarkerArray: every marker, camera frame, status TRACKED,
                           views = bit mask of the views it is visible in (1 frontal, 2 left, 4 right)
  /ground_truth/blobs      mirror_mocap/Blobs: one per visible marker and view, marker_id set
  /tf                      camera frame -> head_truth (the true head pose)
  /ground_truth/blendshapes  mirror_mocap/Blendshapes (with --face ict): the true expression
                           weights, the ICT face's names (browDown_L .. noseSneer_R)

options:
  --out FILE             output bag (required)
  --frames N             number of frames (default 300; with --motion: the recording's length)
  --markers N            facial markers, 50..3000 (default 300), plus 7 rigid head markers
  --colour-classes N     marker colours, 1..64 (default 4: the pigments of config/colours.yaml;
                         more: hues evenly around the colour wheel). Not 4: the classifier's
                         colours file is written as well (see --colours-out)
  --marker-diameter M    marker diameter, metres, 0.001..0.02 (default 0.0035)
  --head-markers N       rigid head markers, 0..7 (default 7)
  --motion FILE          real facial motion: an AnimFace-format CSV (41 named markers, cm, Y up)
  --motion-start S       start this many seconds into the motion file (default 0)
  --expression NAME      built-in facial motion when no --motion: talking (default), jaw_open,
                         smile, pucker, brow_raise, cheek_puff, all, neutral
  --rig FILE             rig description (default: the package's config/rig.yaml)
  --seed S               seed of everything random: layout, colours, brightness, motion, noise (default 1)
  --noise SIGMA          Gaussian pixel noise, 8-bit grey levels (default 2)
  --head-rotation DEG    amplitude of the head rotation about each axis (default 25)
  --head-translation M   amplitude of the head translation along each axis, metres (default 0.03)
  --neutral-seconds S    hold a still neutral face for S seconds at the start (default 0)
  --interlaced           interlaced fields: odd rows exposed half a frame later
  --start-stamp S        stamp of the first frame, seconds (default 1.0)
  --layout-out FILE      marker layout (neutral positions, head frame) to write
                         (default: the --out path without .bag, plus .layout.yaml)
  --colours-out FILE     colour classes as rendered (extraction's ~colours_file) to write
                         (default with --colour-classes: the --out path without .bag, plus
                         .colours.yaml)
  --png-frame K FILE     also save frame K as a PNG image (may be repeated)
  --face NAME            mediapipe (default: the canonical face, --expression / --motion) or ict
                         (the ICT blendshape face with its own marker layout, moved by known
                         ARKit-named weights, see --expressions)
  --expressions CURVES   weights of the ICT face: random (default; smooth, a few shapes at a time,
                         from --seed), visemes (a-i-u-e-o over jaw and lips) or FILE.csv (a Live
                         Link Face CSV as process --blendshapes writes it; default --frames: its length)
  --identity SEED        ICT face of another person: identity weights from N(0, 1) with SEED
  --quiet                print only errors
  -h, --help             this help

exit codes: 0 success, 1 runtime failure (unreadable file, ...), 2 bad options.
)";

struct UsageError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

long parseInt(const std::string& opt, const std::string& v, long lo, long hi) {
  size_t used = 0;
  long x = 0;
  try {
    x = std::stol(v, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != v.size() || v.empty()) throw UsageError(opt + ": '" + v + "' is not an integer");
  if (x < lo || x > hi) throw UsageError(opt + ": " + v + " is out of range " + std::to_string(lo) + ".." + std::to_string(hi));
  return x;
}

double parseReal(const std::string& opt, const std::string& v, double lo, double hi) {
  size_t used = 0;
  double x = 0.0;
  try {
    x = std::stod(v, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != v.size() || v.empty() || !std::isfinite(x)) throw UsageError(opt + ": '" + v + "' is not a number");
  if (x < lo || x > hi) throw UsageError(opt + ": " + v + " is out of range " + std::to_string(lo) + ".." + std::to_string(hi));
  return x;
}

struct Args {
  std::string out, rig_file, layout_out, colours_out;
  bool colour_classes_given = false;
  bool blendshape_curves_given = false;
  bool expression_given = false;
  long frames = -1;
  double start_stamp = 1.0;
  bool quiet = false;
  std::map<long, std::string> png_frames;
  sim::SimOptions sim;
};

Args parse(int argc, char** argv) {
  Args a;
  std::vector<std::string> v(argv + 1, argv + argc);
  for (size_t i = 0; i < v.size(); ++i) {
    const std::string& o = v[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= v.size()) throw UsageError(o + " needs a value");
      return v[++i];
    };
    if (o == "-h" || o == "--help") {
      std::cout << kUsage;
      std::exit(0);
    } else if (o == "--out") {
      a.out = value();
    } else if (o == "--frames") {
      a.frames = parseInt(o, value(), 1, 10000000);
    } else if (o == "--markers") {
      a.sim.num_markers = static_cast<int>(parseInt(o, value(), 50, 3000));
    } else if (o == "--colour-classes") {
      a.sim.num_colour_classes = static_cast<int>(parseInt(o, value(), 1, sim::kMaxColourClasses));
      a.colour_classes_given = true;
    } else if (o == "--marker-diameter") {
      a.sim.marker_diameter_m = parseReal(o, value(), 0.001, 0.02);
    } else if (o == "--head-markers") {
      a.sim.num_head_markers = static_cast<int>(parseInt(o, value(), 0, 7));
    } else if (o == "--motion") {
      a.sim.motion_file = value();
    } else if (o == "--motion-start") {
      a.sim.motion_start_s = parseReal(o, value(), 0.0, 1e6);
    } else if (o == "--expression") {
      a.sim.expression = value();
      a.expression_given = true;
    } else if (o == "--rig") {
      a.rig_file = value();
    } else if (o == "--seed") {
      a.sim.seed = static_cast<std::uint32_t>(parseInt(o, value(), 0, 4294967295L));
    } else if (o == "--noise") {
      a.sim.noise_sigma = parseReal(o, value(), 0.0, 64.0);
    } else if (o == "--head-rotation") {
      a.sim.head_rotation_deg = parseReal(o, value(), 0.0, 60.0);
    } else if (o == "--head-translation") {
      a.sim.head_translation_m = parseReal(o, value(), 0.0, 0.1);
    } else if (o == "--neutral-seconds") {
      a.sim.neutral_seconds = parseReal(o, value(), 0.0, 1e6);
    } else if (o == "--interlaced") {
      a.sim.interlaced = true;
    } else if (o == "--start-stamp") {
      a.start_stamp = parseReal(o, value(), 0.0, 4e9);
    } else if (o == "--layout-out") {
      a.layout_out = value();
    } else if (o == "--colours-out") {
      a.colours_out = value();
    } else if (o == "--png-frame") {
      const long k = parseInt(o, value(), 0, 10000000);
      a.png_frames[k] = value();
    } else if (o == "--face") {
      a.sim.face = value();
      if (a.sim.face != "mediapipe" && a.sim.face != "ict") throw UsageError("--face must be mediapipe or ict");
    } else if (o == "--expressions") {
      a.sim.blendshape_curves = value();
      a.blendshape_curves_given = true;
    } else if (o == "--identity") {
      a.sim.identity_seed = parseInt(o, value(), 0, 4294967295L);
    } else if (o == "--quiet") {
      a.quiet = true;
    } else {
      throw UsageError("unknown option '" + o + "'");
    }
  }
  if (a.out.empty()) throw UsageError("--out is required");
  if (a.sim.face != "ict" && (a.blendshape_curves_given || a.sim.identity_seed >= 0)) {
    throw UsageError("--expressions and --identity need --face ict");
  }
  if (a.sim.face == "ict" && (a.expression_given || !a.sim.motion_file.empty())) {
    throw UsageError("--face ict moves by --expressions (random, visemes or a CSV), not --expression or --motion");
  }
  static const std::vector<std::string> expressions = {"talking", "jaw_open", "smile", "pucker",
                                                       "brow_raise", "cheek_puff", "all", "neutral"};
  if (std::find(expressions.begin(), expressions.end(), a.sim.expression) == expressions.end()) {
    throw UsageError("--expression: unknown expression '" + a.sim.expression + "'");
  }
  const std::string base = a.out.size() > 4 && a.out.substr(a.out.size() - 4) == ".bag" ? a.out.substr(0, a.out.size() - 4) : a.out;
  if (a.layout_out.empty()) a.layout_out = base + ".layout.yaml";
  // The shipped colours file describes the 4 default pigments; any other palette needs its own.
  if (a.colours_out.empty() && a.colour_classes_given && a.sim.num_colour_classes != sim::kNumColourClasses) {
    a.colours_out = base + ".colours.yaml";
  }
  if (a.rig_file.empty()) a.rig_file = defaultConfigFile("rig.yaml");
  return a;
}

}  // namespace

int main(int argc, char** argv) {
  Args args;
  try {
    args = parse(argc, argv);
  } catch (const UsageError& e) {
    std::cerr << "simulate: " << e.what() << "\n(see simulate --help)\n";
    return 2;
  }
  try {
    const core::RigConfig rig = core::loadRig(args.rig_file);
    const sim::Simulator simulator(rig, args.sim);
    std::uint32_t frames = 300;
    if (args.frames > 0) {
      frames = static_cast<std::uint32_t>(args.frames);
    } else if (simulator.motionFrames() > 0) {
      frames = simulator.motionFrames();
    }
    for (const auto& [k, file] : args.png_frames) {
      if (k >= static_cast<long>(frames)) {
        std::cerr << "simulate: --png-frame " << k << " is beyond the clip (" << frames << " frames)\n(see simulate --help)\n";
        return 2;
      }
    }
    core::saveLayout(simulator.layout(), args.layout_out);
    if (!args.colours_out.empty()) {
      core::saveColourClasses(sim::renderedColourClasses(args.sim.num_colour_classes), args.colours_out,
                              "Colour classes of a simulated rig painted with " +
                                  std::to_string(args.sim.num_colour_classes) + " colours, as the simulator renders them");
    }
    rosbag::Bag bag(args.out, rosbag::bagmode::Write);
    const std::string& frame_id = rig.camera_frame;
    sensor_msgs::CameraInfo info = conversions::toCameraInfo(rig.camera, frame_id);
    double sim_seconds = 0.0;
    long visible = 0, total = 0;
    cv::Mat image;
    const auto wall0 = std::chrono::steady_clock::now();
    for (std::uint32_t f = 0; f < frames; ++f) {
      const auto t0 = std::chrono::steady_clock::now();
      const sim::FrameTruth truth = simulator.truth(f);
      simulator.render(truth, image);
      sim_seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      visible += truth.numVisibleFrontalAndMirror();
      total += static_cast<long>(truth.positions.size());

      std_msgs::Header header;
      header.seq = f;
      header.stamp = ros::Time(args.start_stamp + truth.stamp);
      header.frame_id = frame_id;
      const sensor_msgs::ImagePtr img = cv_bridge::CvImage(header, "bgr8", image).toImageMsg();
      info.header = header;
      MarkerArray markers;
      conversions::toMsg(simulator.truthMarkers(truth), markers);
      markers.header = header;
      Blobs blobs;
      conversions::toMsg(simulator.truthBlobs(truth), blobs);
      blobs.header = header;
      tf2_msgs::TFMessage tf;
      geometry_msgs::TransformStamped head;
      head.header = header;
      head.child_frame_id = "head_truth";
      head.transform = conversions::toTransformMsg(truth.head_pose);
      tf.transforms.push_back(head);

      bag.write("/camera/image_raw", header.stamp, *img);
      bag.write("/camera/camera_info", header.stamp, info);
      bag.write("/ground_truth/markers", header.stamp, markers);
      bag.write("/ground_truth/blobs", header.stamp, blobs);
      bag.write("/tf", header.stamp, tf);
      if (!truth.blendshape_weights.empty()) {
        Blendshapes shapes;
        shapes.header = header;
        shapes.header.frame_id = "head_truth";
        shapes.names = simulator.blendshapeNames();
        shapes.weights.assign(truth.blendshape_weights.begin(), truth.blendshape_weights.end());
        bag.write("/ground_truth/blendshapes", header.stamp, shapes);
      }

      const auto png = args.png_frames.find(static_cast<long>(f));
      if (png != args.png_frames.end() && !cv::imwrite(png->second, image)) {
        throw std::runtime_error("cannot write PNG '" + png->second + "'");
      }
    }
    bag.close();
    const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
    if (!args.quiet) {
      std::printf("simulate: wrote %u frames (%dx%d at %.2f fps, %zu markers) to %s, layout to %s\n", frames,
                  rig.camera.width(), rig.camera.height(), rig.fps, simulator.layout().markers.size(), args.out.c_str(),
                  args.layout_out.c_str());
      if (!args.colours_out.empty()) std::printf("simulate: colour classes to %s\n", args.colours_out.c_str());
      std::printf("simulate: simulation %.1f frames/s (truth + render), %.1f frames/s including the bag; "
                  "%.1f %% of markers visible frontally and in >= 1 mirror\n",
                  frames / std::max(sim_seconds, 1e-9), frames / std::max(wall, 1e-9), 100.0 * visible / std::max(total, 1L));
    }
  } catch (const std::invalid_argument& e) {  // an option the simulator rejects
    std::cerr << "simulate: " << e.what() << "\n(see simulate --help)\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "simulate: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
