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

#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "mirror_mocap/core/mirror_calibration.h"
#include "mirror_mocap/core/rig.h"

using namespace mirror_mocap::core;

namespace {
const char* kUsage =
    "usage:\n"
    "  calibrate_mirrors board --rig RIG.yaml --mirror left|right --pattern COLSxROWS --square METRES --out OUT.yaml "
    "IMAGE...\n"
    "  calibrate_mirrors pairs --rig RIG.yaml --mirror left|right --pairs FILE --known I J METRES --out OUT.yaml\n"
    "  calibrate_mirrors virtual-pose --camera K.txt --model MODEL.txt [--model-scale S] CORNERS.txt...\n";

struct UsageError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

std::vector<std::vector<double>> readNumbers(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error("cannot open '" + path + "'");
  std::vector<std::vector<double>> rows;
  std::string line;
  while (std::getline(in, line)) {
    const auto hash = line.find('#');
    if (hash != std::string::npos) line.erase(hash);
    for (char& c : line) {
      if (c == ',') c = ' ';
    }
    std::istringstream ss(line);
    std::vector<double> row;
    double v;
    while (ss >> v) row.push_back(v);
    if (!row.empty()) rows.push_back(row);
  }
  return rows;
}

struct Args {
  std::map<std::string, std::vector<std::string>> options;
  std::vector<std::string> positional;
  std::string get(const std::string& key) const {
    auto it = options.find(key);
    if (it == options.end() || it->second.empty()) throw UsageError("missing --" + key);
    return it->second[0];
  }
  bool has(const std::string& key) const { return options.count(key) > 0; }
};

Args parse(int argc, char** argv, const std::map<std::string, int>& arity) {
  Args a;
  for (int i = 2; i < argc; ++i) {
    const std::string s = argv[i];
    if (s.rfind("--", 0) == 0) {
      const std::string key = s.substr(2);
      auto it = arity.find(key);
      if (it == arity.end()) throw UsageError("unknown option " + s);
      if (i + it->second >= argc) throw UsageError(s + " needs " + std::to_string(it->second) + " value(s)");
      for (int k = 0; k < it->second; ++k) a.options[key].push_back(argv[++i]);
    } else {
      a.positional.push_back(s);
    }
  }
  return a;
}

double number(const std::string& s, const std::string& what) {
  try {
    std::size_t used = 0;
    const double v = std::stod(s, &used);
    if (used != s.size() || !std::isfinite(v)) throw std::invalid_argument(s);
    return v;
  } catch (const std::exception&) {
    throw UsageError(what + ": '" + s + "' is not a finite number");
  }
}

View mirrorView(const std::string& name) {
  if (name == "left") return View::LeftMirror;
  if (name == "right") return View::RightMirror;
  throw UsageError("--mirror must be left or right, got '" + name + "'");
}

// Replaces one mirror's plane (keeping its extent, the centre moved onto the new plane) and saves.
void writeRig(RigConfig rig, View view, const Eigen::Vector3d& normal, double distance, const std::string& out) {
  MirrorPlane& old = view == View::LeftMirror ? rig.left_mirror : rig.right_mirror;
  const Eigen::Vector3d centre = old.centre() - (normal.dot(old.centre()) + distance) * normal;
  old = MirrorPlane(old.name(), normal, distance, centre, old.width(), old.height());
  saveRig(rig, out);
  // Read back: the written file must load.
  loadRig(out);
}

int board(int argc, char** argv) {
  const Args a = parse(argc, argv, {{"rig", 1}, {"mirror", 1}, {"pattern", 1}, {"square", 1}, {"out", 1}});
  const RigConfig rig = loadRig(a.get("rig"));
  const View view = mirrorView(a.get("mirror"));
  int cols = 0, rows = 0;
  if (std::sscanf(a.get("pattern").c_str(), "%dx%d", &cols, &rows) != 2 || cols < 2 || rows < 2 || cols == rows) {
    throw UsageError("--pattern must be COLSxROWS inner corners, both >= 2 and different (got '" + a.get("pattern") + "')");
  }
  const double square = number(a.get("square"), "--square");
  if (!(square > 0.0)) throw UsageError("--square must be positive");
  const std::string out = a.get("out");
  if (a.positional.empty()) throw UsageError("no images");
  const auto model = chessboardModel(cols, rows, square);
  std::vector<MirrorBoardView> views;
  for (const std::string& path : a.positional) {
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
  std::printf("reprojection RMS %.3f px (direct %.3f, mirrored %.3f, max %.3f); bisector plane alone %.3f px\n",
              cal.rms_px, cal.direct_rms_px, cal.mirrored_rms_px, cal.max_px, cal.initial_rms_px);
  for (std::size_t i = 0; i < cal.real_poses.size(); ++i) {
    std::printf("  image %zu: board at %.4f m, direct RMS %.3f px\n", i, cal.real_poses[i].translation.norm(),
                cal.real_poses[i].rms_px);
  }
  std::printf("change from the input rig: normal %.4f deg, distance %.3f mm\n",
              normalAngle(cal.normal, before.normal()) * 180.0 / M_PI, 1e3 * (cal.distance - before.distance()));
  writeRig(rig, view, cal.normal, cal.distance, out);
  std::printf("wrote %s\n", out.c_str());
  return 0;
}

int pairs(int argc, char** argv) {
  const Args a = parse(argc, argv, {{"rig", 1}, {"mirror", 1}, {"pairs", 1}, {"known", 3}, {"out", 1}});
  const RigConfig rig = loadRig(a.get("rig"));
  const View view = mirrorView(a.get("mirror"));
  const auto& known = a.options.at("known");
  const int i = static_cast<int>(number(known[0], "--known I")), j = static_cast<int>(number(known[1], "--known J"));
  const double length = number(known[2], "--known METRES");
  std::vector<Eigen::Vector2d> p, q;
  for (const auto& row : readNumbers(a.get("pairs"))) {
    if (row.size() != 4) throw std::runtime_error(a.get("pairs") + ": every line needs 4 numbers x y x' y'");
    p.push_back(rig.camera.pixelToNormalised({row[0], row[1]}));
    q.push_back(rig.camera.pixelToNormalised({row[2], row[3]}));
  }
  const PointPairCalibration cal = calibrateMirrorFromPointPairs(p, q, i, j, length);
  std::printf("mirror %s from %zu point pairs: normal [%.9f, %.9f, %.9f], distance %.6f m\n", viewName(view), p.size(),
              cal.normal.x(), cal.normal.y(), cal.normal.z(), cal.distance);
  std::printf("epipolar residual RMS %.3f px\n", cal.epipolar_rms * rig.camera.fx());
  const std::string out = a.get("out");
  writeRig(rig, view, cal.normal, cal.distance, out);
  std::printf("wrote %s\n", out.c_str());
  return 0;
}

int virtualPose(int argc, char** argv) {
  const Args a = parse(argc, argv, {{"camera", 1}, {"model", 1}, {"model-scale", 1}});
  const auto K_rows = readNumbers(a.get("camera"));
  if (K_rows.size() != 3 || K_rows[0].size() != 3 || K_rows[1].size() != 3 || K_rows[2].size() != 3) {
    throw std::runtime_error(a.get("camera") + ": need a 3x3 matrix");
  }
  std::array<double, 9> K{};
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) K[3 * r + c] = K_rows[r][c];
  }
  // The image size only bounds the model's validity; take it generously from the principal point.
  const CameraModel camera(static_cast<int>(2 * K[2]) + 2, static_cast<int>(2 * K[5]) + 2, K, {0, 0, 0, 0, 0});
  const double scale = a.has("model-scale") ? number(a.get("model-scale"), "--model-scale") : 1.0;
  std::vector<Eigen::Vector3d> model;
  for (const auto& row : readNumbers(a.get("model"))) {
    if (row.size() != 3) throw std::runtime_error(a.get("model") + ": every line needs x y z");
    model.emplace_back(scale * row[0], scale * row[1], scale * row[2]);
  }
  if (a.positional.empty()) throw UsageError("no corner files");
  bool all_good = true;
  std::vector<BoardPose> poses;
  std::vector<std::vector<Eigen::Vector2d>> all_pixels;
  for (const std::string& path : a.positional) {
    std::vector<Eigen::Vector2d> pixels;
    for (const auto& row : readNumbers(path)) {
      if (row.size() != 2) throw std::runtime_error(path + ": every line needs x y");
      pixels.emplace_back(row[0], row[1]);
    }
    const BoardPose pose = solveBoardPose(model, pixels, camera, true);
    const Eigen::AngleAxisd aa(pose.rotation);
    std::printf("%s: virtual board at [%.4f, %.4f, %.4f] m, rotation %.3f deg about [%.4f, %.4f, %.4f]; reprojection "
                "RMS %.3f px, max %.3f px\n",
                path.c_str(), pose.translation.x(), pose.translation.y(), pose.translation.z(),
                aa.angle() * 180.0 / M_PI, aa.axis().x(), aa.axis().y(), aa.axis().z(), pose.rms_px, pose.max_px);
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
                  a.positional[i].c_str(), rec.normals[i].x(), rec.normals[i].y(), rec.normals[i].z(),
                  rec.distances[i], rec.reprojection_rms_px[i]);
    }
  }
  return all_good ? 0 : 1;
}
}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::cerr << kUsage;
    return 2;
  }
  const std::string mode = argv[1];
  try {
    if (mode == "board") return board(argc, argv);
    if (mode == "pairs") return pairs(argc, argv);
    if (mode == "virtual-pose") return virtualPose(argc, argv);
    if (mode == "-h" || mode == "--help") {
      std::cout << kUsage;
      return 0;
    }
    throw UsageError("unknown mode '" + mode + "'");
  } catch (const UsageError& e) {
    std::cerr << "calibrate_mirrors: " << e.what() << "\n" << kUsage;
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "calibrate_mirrors: " << e.what() << "\n";
    return 1;
  }
}
