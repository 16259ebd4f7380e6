#include "mirror_mocap/core/blendshape_export.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "mirror_mocap/core/output_files.h"
#include "mirror_mocap/core/rigid_transform.h"

namespace mirror_mocap {
namespace core {

const std::array<const char*, kNumArkitShapes> kArkitNames = {{
    "EyeBlinkLeft",      "EyeLookDownLeft",    "EyeLookInLeft",       "EyeLookOutLeft",   "EyeLookUpLeft",     "EyeSquintLeft",
    "EyeWideLeft",       "EyeBlinkRight",      "EyeLookDownRight",    "EyeLookInRight",   "EyeLookOutRight",   "EyeLookUpRight",
    "EyeSquintRight",    "EyeWideRight",       "JawForward",          "JawLeft",          "JawRight",          "JawOpen",
    "MouthClose",        "MouthFunnel",        "MouthPucker",         "MouthLeft",        "MouthRight",        "MouthSmileLeft",
    "MouthSmileRight",   "MouthFrownLeft",     "MouthFrownRight",     "MouthDimpleLeft",  "MouthDimpleRight",  "MouthStretchLeft",
    "MouthStretchRight", "MouthRollLower",     "MouthRollUpper",      "MouthShrugLower",  "MouthShrugUpper",   "MouthPressLeft",
    "MouthPressRight",   "MouthLowerDownLeft", "MouthLowerDownRight", "MouthUpperUpLeft", "MouthUpperUpRight", "BrowDownLeft",
    "BrowDownRight",     "BrowInnerUp",        "BrowOuterUpLeft",     "BrowOuterUpRight", "CheekPuff",         "CheekSquintLeft",
    "CheekSquintRight",  "NoseSneerLeft",      "NoseSneerRight",      "TongueOut",
}};

const std::array<const char*, kNumLiveLinkExtras> kLiveLinkExtraNames = {{
    "HeadYaw",
    "HeadPitch",
    "HeadRoll",
    "LeftEyeYaw",
    "LeftEyePitch",
    "LeftEyeRoll",
    "RightEyeYaw",
    "RightEyePitch",
    "RightEyeRoll",
}};

std::string arkitNameOf(const std::string& model_name) {
  if (model_name.empty()) return "";
  std::string base = model_name, side;
  if (base.size() > 2 && (base.compare(base.size() - 2, 2, "_L") == 0 || base.compare(base.size() - 2, 2, "_R") == 0)) {
    side = base.back() == 'L' ? "Left" : "Right";
    base.resize(base.size() - 2);
  }
  base[0] = static_cast<char>(std::toupper(static_cast<unsigned char>(base[0])));
  return base + side;
}

ArkitMapping::ArkitMapping(const std::vector<std::string>& model_names) : num_model_(static_cast<int>(model_names.size())) {
  for (int m = 0; m < num_model_; ++m) {
    const std::string name = arkitNameOf(model_names[m]);
    for (int a = 0; a < kNumArkitShapes; ++a) {
      const std::string arkit = kArkitNames[a];
      // BrowInnerUp and CheekPuff are one shape in ARKit, two in a model with _L and _R.
      const bool one_of_a_pair =
          (arkit == "BrowInnerUp" || arkit == "CheekPuff") && (name == arkit + "Left" || name == arkit + "Right");
      if (name == arkit || one_of_a_pair) sources_[a].push_back(m);
    }
  }
}

std::array<double, kNumArkitShapes> ArkitMapping::toArkit(const std::vector<double>& w) const {
  std::array<double, kNumArkitShapes> out{};
  for (int a = 0; a < kNumArkitShapes; ++a) {
    double sum = 0.0;
    int n = 0;
    for (int m : sources_[a]) {
      if (m < static_cast<int>(w.size())) {
        sum += w[m];
        ++n;
      }
    }
    out[a] = n > 0 ? sum / n : 0.0;
  }
  return out;
}

std::vector<double> ArkitMapping::fromArkit(const std::array<double, kNumArkitShapes>& arkit) const {
  std::vector<double> w(num_model_, 0.0);
  for (int a = 0; a < kNumArkitShapes; ++a) {
    for (int m : sources_[a]) w[m] = arkit[a];
  }
  return w;
}

std::vector<std::string> ArkitMapping::missing() const {
  std::vector<std::string> out;
  for (int a = 0; a < kNumArkitShapes; ++a) {
    if (sources_[a].empty()) out.push_back(kArkitNames[a]);
  }
  return out;
}

Eigen::Vector3d headYawPitchRoll(const Eigen::Matrix3d& rotation_from_neutral) {
  const Eigen::Vector3d rxyz = eulerZYXFromRotation(rotation_from_neutral);
  return Eigen::Vector3d(rxyz.y(), rxyz.x(), rxyz.z());
}

std::string liveLinkTimecode(double seconds, double fps) {
  if (!(fps > 0.0)) throw std::invalid_argument("liveLinkTimecode: fps must be positive");
  const double frames_total = std::max(0.0, seconds) * fps;
  const long whole = static_cast<long>(std::floor(frames_total + 1e-9));
  const int milli = std::clamp(static_cast<int>(std::lround((frames_total - whole) * 1000.0)), 0, 999);
  const long per_second = std::max(1L, std::lround(fps));
  const long ff = whole % per_second;
  const long total_s = whole / per_second;
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%02ld:%02ld:%02ld:%02ld.%03d", total_s / 3600, (total_s / 60) % 60, total_s % 60, ff, milli);
  return buf;
}

namespace {

double parseTimecode(const std::string& tc, double fps, const std::string& where) {
  long h = 0, m = 0, s = 0;
  double f = 0.0;
  char c1 = 0, c2 = 0, c3 = 0;
  std::istringstream in(tc);
  if (!(in >> h >> c1 >> m >> c2 >> s >> c3 >> f) || c1 != ':' || c2 != ':' || c3 != ':') {
    throw std::runtime_error(where + ": bad timecode '" + tc + "' (HH:MM:SS:FF.mmm)");
  }
  const long per_second = std::max(1L, std::lround(fps));
  return ((h * 3600 + m * 60 + s) * per_second + f) / fps;
}

}  // namespace

void writeLiveLinkFaceCsv(const std::string& path, const std::vector<LiveLinkFrame>& frames, double fps) {
  std::ofstream out = openForWriting(path, "blendshape CSV");
  out << "Timecode,BlendShapeCount";
  for (const char* n : kArkitNames) out << ',' << n;
  for (const char* n : kLiveLinkExtraNames) out << ',' << n;
  out << '\n';
  char buf[32];
  for (const auto& f : frames) {
    out << liveLinkTimecode(f.time, fps) << ',' << kNumArkitShapes + kNumLiveLinkExtras;
    for (double w : f.weights) {
      std::snprintf(buf, sizeof(buf), ",%.6f", w);
      out << buf;
    }
    for (int k = 0; k < 3; ++k) {
      std::snprintf(buf, sizeof(buf), ",%.6f", f.head_yaw_pitch_roll[k]);
      out << buf;
    }
    for (int k = 3; k < kNumLiveLinkExtras; ++k) out << ",0";
    out << '\n';
  }
  closeWritten(out, path, "blendshape CSV");
}

void writeBlendshapeJson(const std::string& path, const std::vector<LiveLinkFrame>& frames, double fps) {
  std::ofstream out = openForWriting(path, "blendshape JSON");
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.6f", fps);
  out << "{\"fps\": " << buf << ", \"names\": [";
  for (int a = 0; a < kNumArkitShapes; ++a) out << (a ? ", " : "") << '"' << kArkitNames[a] << '"';
  out << "],\n \"frames\": [";
  for (size_t i = 0; i < frames.size(); ++i) {
    const auto& f = frames[i];
    std::snprintf(buf, sizeof(buf), "%.6f", f.time);
    out << (i ? ",\n  " : "\n  ") << "{\"time\": " << buf << ", \"timecode\": \"" << liveLinkTimecode(f.time, fps)
        << "\", \"weights\": [";
    for (int a = 0; a < kNumArkitShapes; ++a) {
      std::snprintf(buf, sizeof(buf), "%.6f", f.weights[a]);
      out << (a ? ", " : "") << buf;
    }
    out << "], \"head_yaw_pitch_roll\": [";
    for (int k = 0; k < 3; ++k) {
      std::snprintf(buf, sizeof(buf), "%.6f", f.head_yaw_pitch_roll[k]);
      out << (k ? ", " : "") << buf;
    }
    out << "]}";
  }
  out << "\n]}\n";
  closeWritten(out, path, "blendshape JSON");
}

std::vector<LiveLinkFrame> readLiveLinkFaceCsv(const std::string& path, double fps) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error("cannot open blendshape CSV '" + path + "'");
  auto split = [](const std::string& line) {
    std::vector<std::string> cells;
    std::string cell;
    std::istringstream ls(line);
    while (std::getline(ls, cell, ',')) {
      while (!cell.empty() && std::isspace(static_cast<unsigned char>(cell.back()))) cell.pop_back();
      while (!cell.empty() && std::isspace(static_cast<unsigned char>(cell.front()))) cell.erase(cell.begin());
      cells.push_back(cell);
    }
    return cells;
  };
  std::string line;
  int line_no = 0;
  if (!std::getline(in, line)) throw std::runtime_error(path + ": empty file");
  ++line_no;
  const std::vector<std::string> header = split(line);
  if (header.empty() || header[0] != "Timecode") throw std::runtime_error(path + ":1: the header must start with Timecode");
  std::array<int, kNumArkitShapes> column;
  column.fill(-1);
  std::array<int, 3> head_column{{-1, -1, -1}};
  for (size_t c = 0; c < header.size(); ++c) {
    for (int a = 0; a < kNumArkitShapes; ++a) {
      if (header[c] == kArkitNames[a]) column[a] = static_cast<int>(c);
    }
    for (int k = 0; k < 3; ++k) {
      if (header[c] == kLiveLinkExtraNames[k]) head_column[k] = static_cast<int>(c);
    }
  }
  if (std::all_of(column.begin(), column.end(), [](int c) { return c < 0; })) {
    throw std::runtime_error(path + ":1: no ARKit blendshape column");
  }
  std::vector<LiveLinkFrame> frames;
  double t0 = 0.0;
  while (std::getline(in, line)) {
    ++line_no;
    if (line.empty()) continue;
    const std::vector<std::string> cells = split(line);
    const std::string where = path + ":" + std::to_string(line_no);
    if (cells.size() < header.size())
      throw std::runtime_error(where + ": " + std::to_string(cells.size()) + " columns, the header has " +
                               std::to_string(header.size()));
    LiveLinkFrame f;
    const double t = parseTimecode(cells[0], fps, where);
    if (frames.empty()) t0 = t;
    f.time = t - t0;
    if (!frames.empty() && !(f.time > frames.back().time)) throw std::runtime_error(where + ": the timecode does not increase");
    auto number = [&](int c) {
      char* end = nullptr;
      const double v = std::strtod(cells[c].c_str(), &end);
      if (end == cells[c].c_str() || *end != '\0' || !std::isfinite(v)) {
        throw std::runtime_error(where + ": '" + cells[c] + "' in column " + header[c] + " is not a number");
      }
      return v;
    };
    for (int a = 0; a < kNumArkitShapes; ++a) {
      if (column[a] >= 0) f.weights[a] = number(column[a]);
    }
    for (int k = 0; k < 3; ++k) {
      if (head_column[k] >= 0) f.head_yaw_pitch_roll[k] = number(head_column[k]);
    }
    frames.push_back(f);
  }
  if (frames.empty()) throw std::runtime_error(path + ": no rows");
  return frames;
}

}  // namespace core
}  // namespace mirror_mocap
