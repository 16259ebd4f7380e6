// calibrate_mirrors: estimates a mirror plane and writes it into a rig file.
//
//   calibrate_mirrors board --rig RIG.yaml --mirror left|right --pattern COLSxROWS --square METRES
//                     --out OUT.yaml IMAGE...
//       a chessboard seen directly and in the mirror at the same time in every image (the direct
//       board inside the frontal view region, the mirrored one inside the mirror's region).
//   calibrate_mirrors pairs --rig RIG.yaml --mirror left|right --pairs FILE --known I J METRES
//                     --out OUT.yaml
//       FILE: one point a line, "x y x' y'" (pixels of the point seen directly and in the mirror);
//       points I and J are METRES apart.
//   calibrate_mirrors virtual-pose --camera K.txt --model MODEL.txt [--model-scale S] CORNERS.txt...
//       a board seen only through a mirror: the pose of its virtual (left-handed) image with the
//       mirrored model, and the reprojection residuals (K.txt: 3x3; MODEL.txt: x y z a line, times S
//       gives metres; CORNERS.txt: x y a line, pixels; no distortion). With >= 3 files (one board,
//       several mirror poses) also recovers the real board and each mirror plane.
// Prints the residuals; exit status 0 on success, 1 on failure, 2 on a usage error.
#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <limits>
#include <string>
#include <vector>

#include "mirror_mocap/core/mirror_calibration.h"
#include "mirror_mocap/core/output_files.h"
#include "mirror_mocap/core/rig.h"
#include "command_line.h"
#include "tool_main.h"

using namespace mirror_mocap::core;
namespace tools = mirror_mocap::tools;

namespace {
namespace po = boost::program_options;
using tools::UsageError;

const char* kUsage =
    "usage:\n"
    "  calibrate_mirrors board --rig RIG.yaml --mirror left|right --pattern COLSxROWS --square METRES --out OUT.yaml "
    "IMAGE...\n"
    "  calibrate_mirrors pairs --rig RIG.yaml --mirror left|right --pairs FILE --known I J METRES --out OUT.yaml\n"
    "  calibrate_mirrors virtual-pose --camera K.txt --model MODEL.txt [--model-scale S] CORNERS.txt...\n";

const char* kTail =
    "exit codes: 0 done; 1 error (a file that cannot be read or written, ...); 2 usage error, or --out is one of\n"
    "the files read.\n";

const std::vector<std::string> kModes = {"board", "pairs", "virtual-pose"};

// What a mode's command line says.
struct Args {
  std::string rig, mirror, pattern, out, pairs, camera, model;
  double square = 0.0, model_scale = 1.0;
  std::vector<std::string> known;  // I J METRES
  std::vector<std::string> files;  // images (board), corner files (virtual-pose)
};

bool parsePattern(const std::string& text, int* cols, int* rows) {
  char rest = 0;
  return std::sscanf(text.c_str(), "%dx%d%c", cols, rows, &rest) == 2 && *cols >= 2 && *rows >= 2 && *cols != *rows;
}

// A mode's options (shown by its --help); `files` names its positional arguments, if any.
po::options_description modeOptions(const std::string& mode, Args& a, std::string* files = nullptr) {
  po::options_description options = tools::optionGroup("options");
  auto common = [&] {
    options.add_options()("rig", po::value(&a.rig)->required()->value_name("RIG.yaml"),
                          "the rig file whose mirror plane is estimated")(
        "mirror", tools::oneOf(&a.mirror, {"left", "right"})->required()->value_name("left|right"), "the mirror to calibrate");
  };
  if (mode == "board") {
    common();
    options.add_options()("pattern",
                          tools::checked<std::string>(
                              &a.pattern,
                              [](const std::string& p) {
                                int c = 0, r = 0;
                                return parsePattern(p, &c, &r);
                              },
                              "COLSxROWS inner corners, both >= 2 and different")
                              ->required()
                              ->value_name("COLSxROWS"),
                          "the chessboard's inner corners (columns x rows, different counts)")(
        "square",
        tools::checked<double>(
            &a.square, [](const double& v) { return v > 0.0 && std::isfinite(v); }, "a positive number")
            ->required()
            ->value_name("METRES"),
        "the chessboard's square side, metres")("out", po::value(&a.out)->required()->value_name("OUT.yaml"),
                                                "the rig file to write, with the new plane");
    if (files) *files = "IMAGE...: images in which the board is seen directly and in the mirror at the same time";
  } else if (mode == "pairs") {
    common();
    options.add_options()("pairs", po::value(&a.pairs)->required()->value_name("FILE"),
                          "one point a line, \"x y x' y'\": pixels of the point seen directly and in the mirror")(
        "known", tools::tuple(&a.known, 3)->required()->value_name("I J METRES"),
        "points I and J (counted from 0 in the file's order) are METRES apart")(
        "out", po::value(&a.out)->required()->value_name("OUT.yaml"), "the rig file to write, with the new plane");
  } else {
    options.add_options()("camera", po::value(&a.camera)->required()->value_name("K.txt"),
                          "the camera matrix, 3x3 (no distortion)")(
        "model", po::value(&a.model)->required()->value_name("MODEL.txt"), "the board's points, x y z a line")(
        "model-scale", tools::withDefault(tools::finite(&a.model_scale), a.model_scale)->value_name("S"),
        "the model's coordinates times S give metres");
    if (files) *files = "CORNERS.txt...: the board's corners seen through a mirror, x y a line, pixels";
  }
  tools::addHelpOption(options);
  return options;
}

// A mode's help: what it does, its positional arguments and its options.
std::string modeHelp(const std::string& mode) {
  Args unused;
  std::string files;
  const po::options_description options = modeOptions(mode, unused, &files);
  const char* what =
      mode == "board"   ? "a chessboard seen directly and in the mirror at the same time in every image (the direct\n"
                          "board inside the frontal view region, the mirrored one inside the mirror's region)"
      : mode == "pairs" ? "points seen directly and in the mirror, two of them a known distance apart"
                        : "a board seen only through a mirror: the pose of its virtual (left-handed) image with the\n"
                          "mirrored model, and the reprojection residuals; with >= 3 corner files (one board, several\n"
                          "mirror poses) also the real board and each mirror plane";
  std::ostringstream out;
  out << what << "\n\n";
  if (!files.empty()) out << "arguments:\n  " << files << "\n\n";
  out << options;
  return out.str();
}

// Parses a mode's command line (argv[2..]); false when --help was given (and printed).
bool parseMode(const std::string& mode, int argc, char** argv, Args& a) {
  std::string files;
  const po::options_description options = modeOptions(mode, a, &files);
  po::options_description hidden;
  hidden.add_options()("file", po::value(&a.files), "positional arguments");
  po::positional_options_description positional;
  if (!files.empty()) positional.add("file", -1);
  if (tools::parseCommandLine(tools::arguments(argc, argv, 2), options, positional, hidden).help) {
    const std::string arguments = files.empty() ? "" : " " + files.substr(0, files.find(':'));
    std::cout << "usage: calibrate_mirrors " << mode << " [options]" << arguments << "\n\n" << modeHelp(mode) << "\n" << kTail;
    return false;
  }
  return true;
}

View mirrorView(const std::string& name) {
  if (name == "left") return View::LeftMirror;
  if (name == "right") return View::RightMirror;
  throw UsageError("option '--mirror' needs one of left, right, got '" + name + "'");
}

// The rig file to write, checked before any work: it may not be one of the files read.
void stageRigOutput(const Args& a, OutputFiles& files) {
  files.addInput(a.rig, "the rig (--rig)");
  files.addInput(a.pairs, "the point pairs (--pairs)");
  for (const std::string& path : a.files) files.addInput(path, "the image");
  files.addOutput(a.out, "the rig file (--out)");
}

// Replaces one mirror's plane (keeping its extent, the centre moved onto the new plane) and saves.
void writeRig(RigConfig rig, View view, const Eigen::Vector3d& normal, double distance, const std::string& out,
              OutputFiles& files) {
  MirrorPlane& old = view == View::LeftMirror ? rig.left_mirror : rig.right_mirror;
  const Eigen::Vector3d centre = old.centre() - (normal.dot(old.centre()) + distance) * normal;
  old = MirrorPlane(old.name(), normal, distance, centre, old.width(), old.height());
  files.write(out, [&](const std::string& path) {
    saveRig(rig, path);
    loadRig(path);  // read back: the written file must load
  });
  files.commit();
}

int board(const Args& a) {
  int cols = 0, rows = 0;
  parsePattern(a.pattern, &cols, &rows);
  if (a.files.empty()) throw UsageError("no images given");
  const RigConfig rig = loadRig(a.rig);
  const View view = mirrorView(a.mirror);
  OutputFiles files;
  stageRigOutput(a, files);
  const double square = a.square;
  const std::string& out = a.out;
  const auto model = chessboardModel(cols, rows, square);
  std::vector<MirrorBoardView> views;
  for (const std::string& path : a.files) {
    const cv::Mat image = cv::imread(path, cv::IMREAD_GRAYSCALE);
    if (image.empty()) {
      std::cerr << "calibrate_mirrors: cannot read image '" << path << "'\n";
      return 1;
    }
    MirrorBoardView v;
    if (!detectMirrorBoardView(image, cols, rows, rig.view_regions[static_cast<int>(View::Frontal)],
                               rig.view_regions[static_cast<int>(view)], &v)) {
      std::cerr << "calibrate_mirrors: " << path << ": board not found in both the frontal and the mirror view; skipped\n";
      continue;
    }
    views.push_back(v);
  }
  if (views.empty()) {
    std::cerr << "calibrate_mirrors: no usable image\n";
    return 1;
  }
  const MirrorCalibration cal = calibrateMirrorFromBoard(model, views, rig.camera);
  const MirrorPlane& before = rig.mirror(view);
  std::printf("mirror %s from %zu image(s): normal [%.9f, %.9f, %.9f], distance %.6f m\n", viewName(view), views.size(),
              cal.normal.x(), cal.normal.y(), cal.normal.z(), cal.distance);
  std::printf("reprojection RMS %.3f px (direct %.3f, mirrored %.3f, max %.3f); bisector plane alone %.3f px\n", cal.rms_px,
              cal.direct_rms_px, cal.mirrored_rms_px, cal.max_px, cal.initial_rms_px);
  for (std::size_t i = 0; i < cal.real_poses.size(); ++i) {
    std::printf("  image %zu: board at %.4f m, direct RMS %.3f px\n", i, cal.real_poses[i].translation.norm(),
                cal.real_poses[i].rms_px);
  }
  std::printf("change from the input rig: normal %.4f deg, distance %.3f mm\n",
              normalAngle(cal.normal, before.normal()) * 180.0 / M_PI, 1e3 * (cal.distance - before.distance()));
  writeRig(rig, view, cal.normal, cal.distance, out, files);
  std::printf("wrote %s\n", out.c_str());
  return 0;
}

int pairs(const Args& a) {
  const int i = tools::number("--known", a.known[0], 0, std::numeric_limits<int>::max());
  const int j = tools::number("--known", a.known[1], 0, std::numeric_limits<int>::max());
  const double length = tools::number<double>(
      "--known", a.known[2], [](const double& v) { return v > 0.0 && std::isfinite(v); }, "a positive number of metres");
  const RigConfig rig = loadRig(a.rig);
  const View view = mirrorView(a.mirror);
  OutputFiles files;
  stageRigOutput(a, files);
  std::vector<Eigen::Vector2d> p, q;
  for (const auto& row : readNumberRows(a.pairs)) {
    if (row.size() != 4) throw std::runtime_error(a.pairs + ": every line needs 4 numbers x y x' y'");
    p.push_back(rig.camera.pixelToNormalised({row[0], row[1]}));
    q.push_back(rig.camera.pixelToNormalised({row[2], row[3]}));
  }
  const PointPairCalibration cal = calibrateMirrorFromPointPairs(p, q, i, j, length);
  std::printf("mirror %s from %zu point pairs: normal [%.9f, %.9f, %.9f], distance %.6f m\n", viewName(view), p.size(),
              cal.normal.x(), cal.normal.y(), cal.normal.z(), cal.distance);
  std::printf("epipolar residual RMS %.3f px\n", cal.epipolar_rms * rig.camera.fx());
  const std::string& out = a.out;
  writeRig(rig, view, cal.normal, cal.distance, out, files);
  std::printf("wrote %s\n", out.c_str());
  return 0;
}

int virtualPose(const Args& a) {
  if (a.files.empty()) throw UsageError("no corner files given");
  const auto K_rows = readNumberRows(a.camera);
  if (K_rows.size() != 3 || K_rows[0].size() != 3 || K_rows[1].size() != 3 || K_rows[2].size() != 3) {
    throw std::runtime_error(a.camera + ": need a 3x3 matrix");
  }
  std::array<double, 9> K{};
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) K[3 * r + c] = K_rows[r][c];
  }
  // Each within what a camera can have, before the image size is taken from the principal point.
  const auto check = [&](int index, const char* name, double lo, double hi) {
    if (!(K[index] >= lo && K[index] <= hi)) {
      throw std::runtime_error(a.camera + ": " + name + " " + tools::text(K[index]) + " is out of range (" + tools::text(lo) +
                               ".." + tools::text(hi) + ")");
    }
  };
  check(0, "fx", kMinFocalLength, kMaxFocalLength);
  check(4, "fy", kMinFocalLength, kMaxFocalLength);
  check(2, "cx", 0.0, kMaxImageSide / 2 - 1);
  check(5, "cy", 0.0, kMaxImageSide / 2 - 1);
  // The image size only bounds the model's validity; take it generously from the principal point.
  const CameraModel camera(static_cast<int>(2 * K[2]) + 2, static_cast<int>(2 * K[5]) + 2, K, {0, 0, 0, 0, 0});
  const double scale = a.model_scale;
  std::vector<Eigen::Vector3d> model;
  for (const auto& row : readNumberRows(a.model)) {
    if (row.size() != 3) throw std::runtime_error(a.model + ": every line needs x y z");
    model.emplace_back(scale * row[0], scale * row[1], scale * row[2]);
  }
  bool all_good = true;
  std::vector<BoardPose> poses;
  std::vector<std::vector<Eigen::Vector2d>> all_pixels;
  for (const std::string& path : a.files) {
    std::vector<Eigen::Vector2d> pixels;
    for (const auto& row : readNumberRows(path)) {
      if (row.size() != 2) throw std::runtime_error(path + ": every line needs x y");
      pixels.emplace_back(row[0], row[1]);
    }
    const BoardPose pose = solveBoardPose(model, pixels, camera, true);
    const Eigen::AngleAxisd aa(pose.rotation);
    std::printf(
        "%s: virtual board at [%.4f, %.4f, %.4f] m, rotation %.3f deg about [%.4f, %.4f, %.4f]; reprojection "
        "RMS %.3f px, max %.3f px\n",
        path.c_str(), pose.translation.x(), pose.translation.y(), pose.translation.z(), aa.angle() * 180.0 / M_PI, aa.axis().x(),
        aa.axis().y(), aa.axis().z(), pose.rms_px, pose.max_px);
    all_good = all_good && std::isfinite(pose.rms_px);
    poses.push_back(pose);
    all_pixels.push_back(pixels);
  }
  if (poses.size() >= 3) {
    // One real board behind all the mirror poses (Takahashi et al.'s orthogonality constraint).
    const MirrorsFromVirtualBoards rec = recoverMirrorsFromVirtualBoards(model, poses, all_pixels, camera);
    std::printf("real board at [%.4f, %.4f, %.4f] m\n", rec.real.translation.x(), rec.real.translation.y(),
                rec.real.translation.z());
    for (std::size_t i = 0; i < rec.normals.size(); ++i) {
      std::printf("%s: mirror normal [%.6f, %.6f, %.6f], distance %.4f m; corners re-predicted with RMS %.3f px\n",
                  a.files[i].c_str(), rec.normals[i].x(), rec.normals[i].y(), rec.normals[i].z(), rec.distances[i],
                  rec.reprojection_rms_px[i]);
    }
  }
  return all_good ? 0 : 1;
}
}  // namespace

int main(int argc, char** argv) {
  const std::string mode = argc >= 2 ? argv[1] : "";
  if (mode == "-h" || mode == "--help") {
    std::cout << kUsage;
    for (const std::string& m : kModes) std::cout << "\ncalibrate_mirrors " << m << ":\n" << modeHelp(m);
    std::cout << "\n" << kTail;
    return 0;
  }
  const bool known_mode = std::find(kModes.begin(), kModes.end(), mode) != kModes.end();
  const std::string tool = known_mode ? "calibrate_mirrors " + mode : "calibrate_mirrors";
  return tools::runReportingErrors(tool, [&] {
    if (!known_mode) {
      throw UsageError(mode.empty() ? "no mode given (board, pairs or virtual-pose)"
                                    : "unknown mode '" + mode + "' (board, pairs or virtual-pose)");
    }
    Args a;
    if (!parseMode(mode, argc, argv, a)) return 0;
    if (mode == "board") return board(a);
    if (mode == "pairs") return pairs(a);
    return virtualPose(a);
  });
}
