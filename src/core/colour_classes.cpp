#include "mirror_mocap/core/colour_classes.h"

#include <opencv2/core.hpp>

#include <cmath>
#include <fstream>
#include <iomanip>
#include <limits>
#include <set>
#include <sstream>
#include <stdexcept>

namespace mirror_mocap {
namespace core {

Eigen::Vector3d normalisedColour(double r, double g, double b) {
  const double n = std::sqrt(r * r + g * g + b * b);
  if (!(n > 0.0)) return Eigen::Vector3d::Zero();
  return {r / n, g / n, b / n};
}

namespace {

[[noreturn]] void fail(const std::string& path, const std::string& key, const std::string& why) {
  throw std::runtime_error("colours file '" + path + "': " + key + ": " + why);
}

void onlyKeys(const std::string& path, const cv::FileNode& node, const std::string& where,
              const std::set<std::string>& allowed) {
  for (const auto& key : node.keys()) {
    if (!allowed.count(key)) fail(path, where.empty() ? key : where + "." + key, "unknown key");
  }
}

void checkClasses(const std::vector<ColourClass>& classes) {
  if (classes.empty()) throw std::invalid_argument("colour classes: none given");
  if (classes.size() >= kNoColourClass) throw std::invalid_argument("colour classes: more than 254");
  for (const auto& c : classes) {
    if (c.samples.empty()) throw std::invalid_argument("colour class '" + c.name + "': no samples");
    for (const auto& s : c.samples) {
      if (!s.allFinite() || std::abs(s.norm() - 1.0) > 1e-6)
        throw std::invalid_argument("colour class '" + c.name + "': a sample is not a unit normalised colour");
    }
  }
}

}  // namespace

std::vector<ColourClass> loadColourClasses(const std::string& path) {
  cv::FileStorage fs;
  try {
    if (!fs.open(path, cv::FileStorage::READ)) fail(path, "file", "cannot be opened");
  } catch (const cv::Exception& e) {
    fail(path, "file", std::string("is not valid YAML (it must start with '%YAML 1.0'): ") + e.what());
  }
  const cv::FileNode root = fs.root();
  onlyKeys(path, root, "", {"classes"});
  const cv::FileNode list = root["classes"];
  if (list.empty() || list.isNone()) fail(path, "classes", "missing or empty");
  if (!list.isSeq()) fail(path, "classes", "not a list");
  if (list.size() == 0) fail(path, "classes", "no classes");
  if (list.size() >= kNoColourClass) fail(path, "classes", "more than 254 classes");

  std::vector<ColourClass> classes;
  std::set<std::string> names;
  for (size_t i = 0; i < list.size(); ++i) {
    const std::string where = "classes[" + std::to_string(i) + "]";
    const cv::FileNode node = list[static_cast<int>(i)];
    if (!node.isMap()) fail(path, where, "not a map with name and samples");
    onlyKeys(path, node, where, {"name", "samples"});
    ColourClass c;
    const cv::FileNode name = node["name"];
    if (name.empty() || !name.isString()) fail(path, where + ".name", "missing or not a string");
    c.name = static_cast<std::string>(name);
    if (c.name.empty()) fail(path, where + ".name", "empty");
    if (!names.insert(c.name).second) fail(path, where + ".name", "duplicate class name '" + c.name + "'");
    const cv::FileNode samples = node["samples"];
    if (samples.empty() || samples.isNone()) fail(path, where + ".samples", "missing or empty (class '" + c.name + "')");
    if (!samples.isSeq()) fail(path, where + ".samples", "not a list");
    if (samples.size() == 0) fail(path, where + ".samples", "no samples (class '" + c.name + "')");
    for (size_t j = 0; j < samples.size(); ++j) {
      const std::string key = where + ".samples[" + std::to_string(j) + "]";
      const cv::FileNode s = samples[static_cast<int>(j)];
      if (!s.isSeq() || s.size() != 3) fail(path, key, "expected 3 numbers [r, g, b]");
      double v[3];
      for (int k = 0; k < 3; ++k) {
        const cv::FileNode e = s[k];
        if (!e.isReal() && !e.isInt()) fail(path, key + "[" + std::to_string(k) + "]", "not a number");
        v[k] = static_cast<double>(e);
        if (!std::isfinite(v[k])) fail(path, key + "[" + std::to_string(k) + "]", "not finite");
        if (v[k] < 0.0) fail(path, key + "[" + std::to_string(k) + "]", "negative");
      }
      if (v[0] + v[1] + v[2] <= 0.0) fail(path, key, "all zero (black has no colour)");
      c.samples.push_back(normalisedColour(v[0], v[1], v[2]));
    }
    classes.push_back(std::move(c));
  }
  return classes;
}

void saveColourClasses(const std::vector<ColourClass>& classes, const std::string& path, const std::string& comment) {
  checkClasses(classes);
  std::ostringstream out;
  out << "%YAML 1.0\n---\n";
  if (!comment.empty()) {
    std::istringstream lines(comment);
    std::string line;
    while (std::getline(lines, line)) out << "# " << line << "\n";
  }
  out << "# Marker colour classes: per class its samples in normalised colour (r, g, b)/|(r, g, b)|.\n";
  out << "classes:\n";
  out << std::fixed << std::setprecision(6);
  for (const auto& c : classes) {
    out << "  - name: \"" << c.name << "\"\n    samples:\n";
    for (const auto& s : c.samples) out << "      - [" << s.x() << ", " << s.y() << ", " << s.z() << "]\n";
  }
  std::ofstream file(path);
  if (!file) throw std::runtime_error("colours file '" + path + "': cannot be written");
  file << out.str();
  if (!file) throw std::runtime_error("colours file '" + path + "': write failed");
}

std::uint8_t nearestColourClass(const std::vector<ColourClass>& classes, const Eigen::Vector3d& normalised,
                                double* nearest_sq, double* other_class_sq) {
  double best = std::numeric_limits<double>::infinity();
  std::uint8_t best_class = kNoColourClass;
  std::vector<double> per_class(classes.size(), std::numeric_limits<double>::infinity());
  if (normalised.isZero()) return kNoColourClass;
  for (size_t c = 0; c < classes.size(); ++c) {
    for (const auto& s : classes[c].samples) {
      const double d = (s - normalised).squaredNorm();
      per_class[c] = std::min(per_class[c], d);
      if (d < best) {
        best = d;
        best_class = static_cast<std::uint8_t>(c);
      }
    }
  }
  if (nearest_sq) *nearest_sq = best;
  if (other_class_sq) {
    double other = std::numeric_limits<double>::infinity();
    for (size_t c = 0; c < classes.size(); ++c)
      if (c != best_class) other = std::min(other, per_class[c]);
    *other_class_sq = other;
  }
  return best_class;
}

Eigen::Vector3d ColourLookup::cellCentreColour(unsigned u, unsigned v) {
  const double r = (u + 0.5) / kBins;
  const double g = (v + 0.5) / kBins;
  const double b = std::max(0.0, 1.0 - r - g);
  return normalisedColour(r, g, b);
}

ColourLookup::ColourLookup(const std::vector<ColourClass>& classes) {
  checkClasses(classes);
  num_classes_ = static_cast<int>(classes.size());
  reciprocal_.assign(3 * 255 + 1, 0);
  for (unsigned s = 1; s < reciprocal_.size(); ++s)
    reciprocal_[s] = static_cast<std::uint32_t>((static_cast<std::uint64_t>(kBins) << kShift) / s);
  table_.assign((kBins + 1) * (kBins + 1), kNoColourClass);
  for (unsigned u = 0; u <= kBins; ++u) {
    // Cells with u + v > kBins cannot be reached (r + g <= r + g + b); they keep kNoColourClass.
    for (unsigned v = 0; u + v <= kBins; ++v)
      table_[u * (kBins + 1) + v] = nearestColourClass(classes, cellCentreColour(u, v));
  }
}

}  // namespace core
}  // namespace mirror_mocap
