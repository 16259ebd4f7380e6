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
#include "mirror_mocap/core/output_files.h"
#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/ros/bag_files.h"
#include "mirror_mocap/ros/conversions.h"
#include "mirror_mocap/ros/package_paths.h"
#include "mirror_mocap/sim/random_rig.h"
#include "mirror_mocap/sim/face_scan.h"
#include "mirror_mocap/sim/simulator.h"
#include "command_line.h"
#include "tool_main.h"

using namespace mirror_mocap;
namespace po = boost::program_options;

namespace {

const char* kHead = R"(usage: simulate --out clip.bag [options]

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
)";

const char* kTail =
    "Outputs are written under temporary names and renamed into place when the run succeeds.\n"
    "exit codes: 0 done; 1 error (unreadable file, a file that cannot be written); 2 bad options or an output\n"
    "that is an input or another output.\n";

const std::vector<std::string> kExpressions = {"talking",    "jaw_open",   "smile", "pucker",
                                               "brow_raise", "cheek_puff", "all",   "neutral"};

struct Args {
  std::string out, rig_file, layout_out, colours_out, rig_out;
  long random_rig = -1;  // >= 0: draw the rig from this seed
  std::string scan_out;  // --scan-out
  std::string face_out;  // --face-out
  sim::FaceScanOptions scan;
  long frames = -1;
  double start_stamp = 1.0;
  bool quiet = false;
  std::map<long, std::string> png_frames;
  std::vector<std::string> hidden_head_markers;  // --hide-head-marker specs
  sim::SimOptions sim;
};

// The options; their values go into `a` (and `seed`, `png_frames` for the conversions after parsing).
po::options_description describeOptions(Args& a, long& seed, std::vector<std::string>& png_frames) {
  sim::SimOptions& s = a.sim;
  po::options_description options = tools::optionGroup("options");
  options.add_options()("out", po::value(&a.out)->required()->value_name("FILE"), "output bag (required)")(
      "frames", tools::inRange(&a.frames, 1L, 10000000L)->value_name("N"),
      "number of frames (default 300; with --motion: the recording's length)")(
      "markers", tools::inRange(&s.num_markers, 50, 3000)->default_value(s.num_markers)->value_name("N"),
      "facial markers, 50..3000, plus the rigid head markers")(
      "colour-classes",
      tools::inRange(&s.num_colour_classes, 1, sim::kMaxColourClasses)->default_value(s.num_colour_classes)->value_name("N"),
      ("marker colours, 1.." + std::to_string(sim::kMaxColourClasses) +
       " (4: the pigments of config/colours.yaml; more: hues evenly around the colour wheel). Not 4: the "
       "classifier's colours file is written as well (see --colours-out)")
          .c_str())("marker-diameter",
                    tools::withDefault(tools::inRange(&s.marker_diameter_m, 0.001, 0.02), s.marker_diameter_m)->value_name("M"),
                    "marker diameter, metres, 0.001..0.02")(
      "head-markers", tools::inRange(&s.num_head_markers, 0, 7)->default_value(s.num_head_markers)->value_name("N"),
      "rigid head markers, 0..7")("motion", po::value(&s.motion_file)->value_name("FILE"),
                                  "real facial motion: an AnimFace-format CSV (41 named markers, cm, Y up)")(
      "motion-start", tools::withDefault(tools::inRange(&s.motion_start_s, 0.0, 1e6), s.motion_start_s)->value_name("S"),
      "start this many seconds into the motion file")(
      "expression", tools::oneOf(&s.expression, kExpressions)->default_value(s.expression)->value_name("NAME"),
      "built-in facial motion when no --motion: talking, jaw_open, smile, pucker, brow_raise, cheek_puff, all, "
      "neutral")("rig", po::value(&a.rig_file)->value_name("FILE"), "rig description (default: the package's config/rig.yaml)")(
      "random-rig", tools::inRange(&a.random_rig, 0L, 4294967295L)->value_name("SEED"),
      "draw a rig from SEED instead (image 720x480 or 1280x720, focal length 500..800 px, mild distortion, head "
      "0.50..0.65 m away, mirrors at x +-0.14..0.20 m, z 0.30..0.40 m, 0.18..0.26 m wide, turned to the face; view "
      "borders and face box from the geometry) and write it (see --rig-out)")(
      "rig-out", po::value(&a.rig_out)->value_name("FILE"),
      "with --random-rig: the rig file to write (default: the --out path without .bag, plus .rig.yaml; process "
      "reads it from there)")(
      "head-distance", tools::withDefault(tools::inRange(&s.head_distance_m, 0.2, 2.0), s.head_distance_m)->value_name("M"),
      "distance of the neutral head centre from the camera, metres, 0.2..2 (--random-rig draws it)")(
      "head-speed", tools::withDefault(tools::inRange(&s.head_speed, 0.0, 20.0), s.head_speed)->value_name("S"),
      "speed of the simulated head motion, 0..20 (1: the default; 2: twice as fast, half the period)")(
      "shutter", tools::withDefault(tools::inRange(&s.shutter, 0.0, 1.0), s.shutter)->value_name("F"),
      "exposure as a fraction of the frame period, 0..1: each frame is blurred over it, centred on its stamp "
      "(0: no motion blur)")(
      "expression-scale", tools::withDefault(tools::inRange(&s.expression_scale, 0.0, 4.0), s.expression_scale)->value_name("S"),
      "scales the facial motion, 0..4 (1: as recorded or built in; the ICT face's weights stay within 0..1)")(
      "seed", tools::inRange(&seed, 0L, 4294967295L)->default_value(seed)->value_name("S"),
      "seed of everything random: layout, colours, brightness, motion, noise")(
      "noise", tools::withDefault(tools::inRange(&s.noise_sigma, 0.0, 64.0), s.noise_sigma)->value_name("SIGMA"),
      "Gaussian pixel noise, 8-bit grey levels, 0..64")(
      "head-rotation",
      tools::withDefault(tools::inRange(&s.head_rotation_deg, 0.0, 60.0), s.head_rotation_deg)->value_name("DEG"),
      "amplitude of the head rotation about each axis, degrees, 0..60")(
      "head-translation",
      tools::withDefault(tools::inRange(&s.head_translation_m, 0.0, 0.1), s.head_translation_m)->value_name("M"),
      "amplitude of the head translation along each axis, metres, 0..0.1")(
      "neutral-seconds", tools::withDefault(tools::inRange(&s.neutral_seconds, 0.0, 1e6), s.neutral_seconds)->value_name("S"),
      "hold a still neutral face for S seconds at the start")
      // Initialisation footage (init_layout): the paper's neutral start, head markers of their own
      // colour, a scan of the face.
      ("neutral-start", tools::withDefault(tools::inRange(&s.neutral_start_s, 0.0, 1e6), s.neutral_start_s)->value_name("S"),
       "start with S seconds of a neutral face whose head moves slowly right-up, right-down, left-up and left-down "
       "(the paper's initialisation), then the motion")(
          "head-colour",
          tools::inRange(&s.head_colour, -1, sim::kMaxColourClasses - 1)->default_value(s.head_colour)->value_name("K"),
          "the head markers wear colour class K and no facial marker does (-1: they share the classes)")(
          "scan-out", po::value(&a.scan_out)->value_name("FILE.obj"),
          "also write the neutral face as a 3D scanner gives it (OBJ, metres, a frame of its own, --scan-noise) and "
          "the true pairs for init_layout --scan (FILE.pairs.yaml: frontal pixels of the first frame, scan points)")(
          "face-out", po::value(&a.face_out)->value_name("FILE.obj"),
          "also write the face's neutral mesh (OBJ, head frame, metres), as process --face / --target and "
          "track.launch face:= / target:= take it (with --face ict --identity: another person's ICT face)")(
          "scan-noise", tools::withDefault(tools::inRange(&a.scan.noise_sigma, 0.0, 0.01), a.scan.noise_sigma)->value_name("M"),
          "the scan's noise, sigma per vertex coordinate, metres")("interlaced", po::bool_switch(&s.interlaced),
                                                                   "interlaced fields: odd rows exposed half a frame later")(
          "start-stamp", tools::withDefault(tools::bagStamp(&a.start_stamp), a.start_stamp)->value_name("S"),
          "stamp of the first frame, seconds")(
          "layout-out", po::value(&a.layout_out)->value_name("FILE"),
          "marker layout (neutral positions, head frame) to write (default: the --out path without .bag, plus "
          ".layout.yaml)")(
          "colours-out", po::value(&a.colours_out)->value_name("FILE"),
          "colour classes as rendered (extraction's ~colours_file) to write (default with --colour-classes other "
          "than 4: the --out path without .bag, plus .colours.yaml)")(
          "png-frame", tools::tuple(&png_frames, 2)->composing()->value_name("K FILE"),
          "also save frame K as a PNG image (may be repeated)")(
          "face", tools::oneOf(&s.face, {"mediapipe", "ict"})->default_value(s.face)->value_name("NAME"),
          "mediapipe (the canonical face, moved by --expression / --motion) or ict (the ICT blendshape face with "
          "its own marker layout, moved by known ARKit-named weights, see --expressions)")(
          "expressions", po::value(&s.blendshape_curves)->value_name("CURVES"),
          "weights of the ICT face: random (default; smooth, a few shapes at a time, from --seed), visemes "
          "(a-i-u-e-o over jaw and lips) or FILE.csv (a Live Link Face CSV as process --blendshapes writes it; "
          "default --frames: its length)")(
          "identity", tools::inRange(&s.identity_seed, 0L, 4294967295L)->value_name("SEED"),
          "another person's face: the ICT face model's identity weights from N(0, 1) with SEED (the MediaPipe face "
          "takes the same identity's shape)")("quiet", po::bool_switch(&a.quiet), "print only errors");
  // A head marker hidden from some views, with a decoy (sim/hidden_head_marker.h).
  options.add_options()("hide-head-marker", po::value(&a.hidden_head_markers)->composing()->value_name("ID:FROM:TO:VIEWS"),
                        "head marker ID seen only in VIEWS (comma-separated frontal, left, right; or none) in frames "
                        "FROM..TO, with a same-colour facial marker (a decoy, appended to the layout) where it would "
                        "show in the other views (may be repeated)");
  tools::addHelpOption(options);
  return options;
}

Args parse(int argc, char** argv) {
  Args a;
  long seed = a.sim.seed;
  std::vector<std::string> png_frames;
  const po::options_description options = describeOptions(a, seed, png_frames);
  const tools::CommandLine line = tools::parseCommandLine(tools::arguments(argc, argv), options);
  if (line.help) {
    std::cout << tools::helpText(kHead, options, kTail);
    std::exit(0);
  }
  a.sim.seed = static_cast<std::uint32_t>(seed);
  if (a.sim.face != "ict" && line.given("expressions")) throw tools::UsageError("--expressions needs --face ict");
  if (line.given("random-rig") && (line.given("rig") || line.given("head-distance"))) {
    throw tools::UsageError("--random-rig draws the rig and the head distance: give neither --rig nor --head-distance");
  }
  if (line.given("rig-out") && !line.given("random-rig")) throw tools::UsageError("--rig-out needs --random-rig");
  if (a.sim.face == "ict" && (line.given("expression") || line.given("motion"))) {
    throw tools::UsageError("--face ict moves by --expressions (random, visemes or a CSV), not --expression or --motion");
  }
  for (const std::string& spec : a.hidden_head_markers) {
    try {
      a.sim.hidden_head_markers.push_back(sim::parseHiddenHeadMarker(spec));
    } catch (const std::invalid_argument& e) {
      throw tools::UsageError(std::string("option '--hide-head-marker': ") + e.what());
    }
  }
  for (std::size_t k = 0; k + 1 < png_frames.size(); k += 2) {
    a.png_frames[tools::number("--png-frame", png_frames[k], 0L, 10000000L)] = png_frames[k + 1];
  }
  const std::string base =
      a.out.size() > 4 && a.out.substr(a.out.size() - 4) == ".bag" ? a.out.substr(0, a.out.size() - 4) : a.out;
  if (a.layout_out.empty()) a.layout_out = base + ".layout.yaml";
  if (a.rig_out.empty() && a.random_rig >= 0) a.rig_out = base + ".rig.yaml";
  // The shipped colours file describes the 4 default pigments; any other palette needs its own.
  if (a.colours_out.empty() && line.given("colour-classes") && a.sim.num_colour_classes != sim::kNumColourClasses) {
    a.colours_out = base + ".colours.yaml";
  }
  if (a.rig_file.empty()) a.rig_file = defaultConfigFile("rig.yaml");
  return a;
}

int simulate(const Args& args) {
  usePackageDataDirectory();
  core::RigConfig rig;
  sim::SimOptions sim_options = args.sim;
  std::string random_rig_description;
  if (args.random_rig >= 0) {
    const sim::RandomRig drawn = sim::drawRandomRig(static_cast<std::uint32_t>(args.random_rig), sim_options);
    rig = drawn.rig;
    sim_options.head_distance_m = drawn.head_distance_m;
    random_rig_description = "random rig " + std::to_string(args.random_rig) + " (draw " + std::to_string(drawn.attempts) +
                             "): " + sim::describeRandomRig(drawn);
  } else {
    rig = core::loadRig(args.rig_file);
  }
  const sim::Simulator simulator(rig, sim_options);
  std::uint32_t frames = 300;
  if (args.frames > 0) {
    frames = static_cast<std::uint32_t>(args.frames);
  } else if (simulator.motionFrames() > 0) {
    frames = simulator.motionFrames();
  }
  for (const auto& [k, file] : args.png_frames) {
    if (k >= static_cast<long>(frames)) {
      throw tools::UsageError("option '--png-frame' needs a frame of the clip (0.." + std::to_string(frames - 1) + "), got '" +
                              std::to_string(k) + "'");
    }
  }
  core::OutputFiles files;
  files.addInput(args.rig_file, "the rig file (--rig)");
  files.addInput(args.sim.motion_file, "the motion file (--motion)");
  files.addInput(args.sim.blendshape_curves, "the expressions file (--expressions)");
  files.addOutput(args.out, "the clip (--out)");
  files.addOutput(args.layout_out, "the layout (--layout-out)");
  if (!args.colours_out.empty()) files.addOutput(args.colours_out, "the colours file (--colours-out)");
  if (!args.rig_out.empty()) files.addOutput(args.rig_out, "the drawn rig (--rig-out)");
  const std::string scan_pairs_out =
      args.scan_out.empty() ? "" : args.scan_out.substr(0, args.scan_out.find_last_of('.')) + ".pairs.yaml";
  if (!args.scan_out.empty()) {
    files.addOutput(args.scan_out, "the scan (--scan-out)");
    files.addOutput(scan_pairs_out, "the scan's true pairs");
  }
  if (!args.face_out.empty()) files.addOutput(args.face_out, "the face mesh (--face-out)");
  for (const auto& [k, file] : args.png_frames) files.addOutput(file, "the PNG of frame " + std::to_string(k) + " (--png-frame)");

  files.write(args.layout_out, [&](const std::string& path) { core::saveLayout(simulator.layout(), path); });
  if (!args.rig_out.empty()) files.write(args.rig_out, [&](const std::string& path) { core::saveRig(rig, path); });
  if (!args.scan_out.empty()) {
    sim::FaceScanOptions scan_options = args.scan;
    scan_options.seed = args.sim.seed;
    const sim::FaceScan scan = sim::makeFaceScan(simulator, scan_options);
    files.write(args.scan_out, [&](const std::string& path) { sim::writeObj(scan.mesh, path); });
    files.write(scan_pairs_out, [&](const std::string& path) {
      core::saveScanPairs(scan.pairs, path, "the true pairs of the simulated scan " + args.scan_out);
    });
  }
  if (!args.face_out.empty()) {
    files.write(args.face_out, [&](const std::string& path) {
      sim::writeObj(core::ScanMesh{simulator.neutralMeshVertices(), simulator.meshTriangles()}, path);
    });
  }
  if (!args.colours_out.empty()) {
    files.write(args.colours_out, [&](const std::string& path) {
      core::saveColourClasses(sim::renderedColourClasses(args.sim.num_colour_classes), path,
                              "Colour classes of a simulated rig painted with " + std::to_string(args.sim.num_colour_classes) +
                                  " colours, as the simulator renders them");
    });
  }
  BagWriter bag(files.writePath(args.out), args.out, "the clip (--out)");
  const std::string& frame_id = rig.camera_frame;
  sensor_msgs::CameraInfo info = conversions::toCameraInfo(rig.camera, frame_id);
  double sim_seconds = 0.0;
  long visible = 0, total = 0;
  double peak_head_speed = 0.0;  // rad/s between successive frames
  Eigen::Isometry3d previous_head = Eigen::Isometry3d::Identity();
  cv::Mat image;
  const auto wall0 = std::chrono::steady_clock::now();
  for (std::uint32_t f = 0; f < frames; ++f) {
    const auto t0 = std::chrono::steady_clock::now();
    const sim::FrameTruth truth = simulator.truth(f);
    simulator.render(truth, image);
    sim_seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    visible += truth.numVisibleFrontalAndMirror();
    if (f > 0) {
      const Eigen::AngleAxisd turn(previous_head.linear().transpose() * truth.head_pose.linear());
      peak_head_speed = std::max(peak_head_speed, std::abs(turn.angle()) * rig.fps);
    }
    previous_head = truth.head_pose;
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
    if (png != args.png_frames.end()) {
      files.write(png->second, [&](const std::string& path) { core::writeImageFile(path, "PNG", image, ".png"); });
    }
  }
  bag.close();
  files.commit();
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  if (!args.quiet) {
    std::printf("simulate: wrote %u frames (%dx%d at %.2f fps, %zu markers) to %s, layout to %s\n", frames, rig.camera.width(),
                rig.camera.height(), rig.fps, simulator.layout().markers.size(), args.out.c_str(), args.layout_out.c_str());
    if (!args.colours_out.empty()) std::printf("simulate: colour classes to %s\n", args.colours_out.c_str());
    if (!args.rig_out.empty()) {
      std::printf("simulate: %s; written to %s\n", random_rig_description.empty() ? "the rig" : random_rig_description.c_str(),
                  args.rig_out.c_str());
    }
    std::printf(
        "simulate: simulation %.1f frames/s (truth + render), %.1f frames/s including the bag; "
        "%.1f %% of markers visible frontally and in >= 1 mirror\n",
        frames / std::max(sim_seconds, 1e-9), frames / std::max(wall, 1e-9), 100.0 * visible / std::max(total, 1L));
    std::printf("simulate: head turning at up to %.1f deg/s\n", peak_head_speed * 180.0 / M_PI);
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  return tools::runReportingErrors("simulate", [&] {
    const Args args = parse(argc, argv);
    try {
      return simulate(args);
    } catch (const std::invalid_argument& e) {  // an option the simulator rejects (an output clash is one too)
      throw tools::UsageError(e.what());
    }
  });
}
