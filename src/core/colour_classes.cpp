#include "mirror_mocap/core/colour_classes.h"

#include <opencv2/core.hpp>

#include "mirror_mocap/core/yaml_io.h"

#include <algorithm>
#include <cmath>
#include <numeric>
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

constexpr double kMaxSampleValue = 1e100;

void checkClasses(const std::vector<ColourClass>& classes) {
  if (classes.empty()) throw std::invalid_argument("colour classes: none given");
  if (classes.size() >= kNoColourClass) throw std::invalid_argument("colour classes: more than 254");
  for (std::size_t i = 0; i < classes.size(); ++i) {
    const ColourClass& c = classes[i];
    const std::string where = "colour class '" + c.name + "' (classes[" + std::to_string(i) + "])";
    if (c.samples.empty()) throw std::invalid_argument(where + ": no samples");
    for (std::size_t j = 0; j < c.samples.size(); ++j) {
      const Eigen::Vector3d& s = c.samples[j];
      if (!s.allFinite() || std::abs(s.norm() - 1.0) > 1e-6) {
        std::ostringstream os;
        os << where << ": samples[" << j << "] [" << s.x() << ", " << s.y() << ", " << s.z()
           << "] is not a unit normalised colour (length " << s.norm() << ")";
        throw std::invalid_argument(os.str());
      }
    }
  }
}

}  // namespace

std::vector<ColourClass> loadColourClasses(const std::string& path) {
  const YamlFileReader r("colours file", path);
  const YAML::Node& root = r.root();
  r.onlyKeys(root, "", {"classes", "head_colour"});  // head_colour: core::loadHeadColour
  if (!r.has(root, "classes")) r.fail(root["classes"], "classes", "missing or empty");
  const YAML::Node list = root["classes"];
  if (!list.IsSequence()) r.fail(list, "classes", "not a list");
  if (list.size() == 0) r.fail(list, "classes", "no classes");
  if (list.size() >= kNoColourClass) r.fail(list, "classes", "more than 254 classes");

  std::vector<ColourClass> classes;
  std::set<std::string> names;
  for (std::size_t i = 0; i < list.size(); ++i) {
    const std::string where = "classes[" + std::to_string(i) + "]";
    const YAML::Node node = list[i];
    if (!node.IsMap()) r.fail(node, where, "not a map with name and samples");
    r.onlyKeys(node, where, {"name", "samples"});
    ColourClass c;
    c.name = r.string(node["name"], where + ".name");
    if (c.name.empty()) r.fail(node["name"], where + ".name", "empty");
    if (!names.insert(c.name).second) r.fail(node["name"], where + ".name", "duplicate class name '" + c.name + "'");
    const YAML::Node samples = node["samples"];
    if (!r.has(node, "samples")) r.fail(samples, where + ".samples", "missing or empty (class '" + c.name + "')");
    if (!samples.IsSequence()) r.fail(samples, where + ".samples", "not a list");
    if (samples.size() == 0) r.fail(samples, where + ".samples", "no samples (class '" + c.name + "')");
    for (std::size_t j = 0; j < samples.size(); ++j) {
      const std::string key = where + ".samples[" + std::to_string(j) + "]";
      const YAML::Node s = samples[j];
      if (!s.IsSequence() || s.size() != 3) r.fail(s, key, "expected 3 numbers [r, g, b]");
      double v[3];
      for (std::size_t k = 0; k < 3; ++k) {
        const std::string element = key + "[" + std::to_string(k) + "]";
        v[k] = r.number(s[k], element);
        if (v[k] < 0.0) r.fail(s[k], element, "negative (" + s[k].Scalar() + ")");
        // Any scale of (r, g, b) is one colour; past this its square overflows.
        if (v[k] > kMaxSampleValue) r.fail(s[k], element, s[k].Scalar() + " is out of range (0..1e+100)");
      }
      if (v[0] + v[1] + v[2] <= 0.0) r.fail(s, key, "all zero (black has no colour)");
      const Eigen::Vector3d colour = normalisedColour(v[0], v[1], v[2]);
      if (!colour.allFinite() || std::abs(colour.norm() - 1.0) > 1e-6)
        r.fail(s, key,
               "[" + s[0].Scalar() + ", " + s[1].Scalar() + ", " + s[2].Scalar() +
                   "] cannot be normalised (too small); scale it up (class '" + c.name + "')");
      c.samples.push_back(colour);
    }
    classes.push_back(std::move(c));
  }
  return classes;
}

void saveColourClasses(const std::vector<ColourClass>& classes, const std::string& path, const std::string& comment) {
  try {
    checkClasses(classes);
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument("colours file '" + path + "' not written: " + e.what());
  }
  YAML::Emitter out;
  out.SetIndent(2);
  if (!comment.empty()) {
    std::istringstream lines(comment);
    std::string line;
    while (std::getline(lines, line)) out << YAML::Comment(line) << YAML::Newline;
  }
  out << YAML::Comment("Marker colour classes: per class its samples in normalised colour (r, g, b)/|(r, g, b)|.")
      << YAML::Newline;
  out << YAML::BeginMap << YAML::Key << "classes" << YAML::Value << YAML::BeginSeq;
  for (const auto& c : classes) {
    out << YAML::BeginMap << YAML::Key << "name" << YAML::Value << YAML::DoubleQuoted << c.name;
    out << YAML::Key << "samples" << YAML::Value << YAML::BeginSeq;
    for (const auto& s : c.samples) emitDoubles(out, {s.x(), s.y(), s.z()});
    out << YAML::EndSeq << YAML::EndMap;
  }
  out << YAML::EndSeq << YAML::EndMap;
  writeYamlFile(out, path, "colours file");
}

std::uint8_t nearestColourClass(const std::vector<ColourClass>& classes, const Eigen::Vector3d& normalised, double* nearest_sq,
                                double* other_class_sq) {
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
  table_.assign((kBins + 1) * (kBins + 1) + 3, kNoColourClass);
  for (unsigned u = 0; u <= kBins; ++u) {
    // Cells with u + v > kBins cannot be reached (r + g <= r + g + b); they keep kNoColourClass.
    for (unsigned v = 0; u + v <= kBins; ++v) table_[u * (kBins + 1) + v] = nearestColourClass(classes, cellCentreColour(u, v));
  }
}

void collectBrightColours(const cv::Mat& bgr, double threshold, int stride, std::vector<Eigen::Vector3f>& out) {
  if (bgr.type() != CV_8UC3) throw std::invalid_argument("collectBrightColours: expected an 8-bit BGR image");
  if (stride < 1) throw std::invalid_argument("collectBrightColours: stride must be >= 1");
  const int t = std::clamp(static_cast<int>(std::ceil(threshold * 255.0 - 1e-9)), 1, 255);
  int counter = 0;
  for (int y = 0; y < bgr.rows; ++y) {
    const cv::Vec3b* row = bgr.ptr<cv::Vec3b>(y);
    for (int x = 0; x < bgr.cols; ++x) {
      const cv::Vec3b& p = row[x];
      if (std::max({p[0], p[1], p[2]}) < t) continue;
      if (counter++ % stride) continue;
      out.push_back(normalisedColour(p[2], p[1], p[0]).cast<float>());
    }
  }
}

namespace {

// k-means on rows of `data` (CV_32F, N x 3); returns centres (k x 3) and labels.
cv::Mat kmeans(const cv::Mat& data, int k, int attempts, std::vector<int>& labels) {
  cv::Mat centres, label_mat;
  cv::kmeans(data, k, label_mat, cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 100, 1e-6), attempts,
             cv::KMEANS_PP_CENTERS, centres);
  labels.assign(label_mat.begin<int>(), label_mat.end<int>());
  return centres;
}

double hueOf(const Eigen::Vector3d& c) {
  // Opponent axes: red-green and yellow-blue.
  return std::atan2(std::sqrt(3.0) * (c.y() - c.z()), 2.0 * c.x() - c.y() - c.z());
}

}  // namespace

std::vector<ColourClass> learnColourClasses(const std::vector<Eigen::Vector3f>& colours, const ColourLearningOptions& options,
                                            std::vector<int>* counts) {
  if (options.num_classes < 1 || options.num_classes >= kNoColourClass)
    throw std::invalid_argument("num_classes must be in 1..254");
  if (options.samples_per_class < 1) throw std::invalid_argument("samples_per_class must be >= 1");
  if (options.attempts < 1) throw std::invalid_argument("attempts must be >= 1");
  const size_t needed = static_cast<size_t>(options.num_classes) * options.samples_per_class;
  if (colours.size() < needed)
    throw std::invalid_argument("only " + std::to_string(colours.size()) + " bright pixels, need at least " +
                                std::to_string(needed));
  cv::theRNG().state = options.seed;  // cv::kmeans draws from it: reproducible classes
  cv::Mat data(static_cast<int>(colours.size()), 3, CV_32F);
  for (size_t i = 0; i < colours.size(); ++i)
    for (int k = 0; k < 3; ++k) data.at<float>(static_cast<int>(i), k) = colours[i][k];
  std::vector<int> labels;
  const cv::Mat centres = kmeans(data, options.num_classes, options.attempts, labels);

  struct Learned {
    ColourClass cls;
    Eigen::Vector3d centre;
    int count = 0;
  };
  std::vector<Learned> learned(options.num_classes);
  for (int c = 0; c < options.num_classes; ++c) {
    learned[c].centre = normalisedColour(centres.at<float>(c, 0), centres.at<float>(c, 1), centres.at<float>(c, 2));
    cv::Mat members;
    for (size_t i = 0; i < labels.size(); ++i)
      if (labels[i] == c) members.push_back(data.row(static_cast<int>(i)));
    learned[c].count = members.rows;
    const int s = std::min(options.samples_per_class, members.rows);
    if (s <= 1) {
      learned[c].cls.samples.push_back(learned[c].centre);
      continue;
    }
    std::vector<int> sub_labels;
    const cv::Mat sub = kmeans(members, s, 1, sub_labels);
    for (int j = 0; j < s; ++j)
      learned[c].cls.samples.push_back(normalisedColour(sub.at<float>(j, 0), sub.at<float>(j, 1), sub.at<float>(j, 2)));
  }
  std::sort(learned.begin(), learned.end(), [](const Learned& a, const Learned& b) { return hueOf(a.centre) < hueOf(b.centre); });
  std::vector<ColourClass> out;
  if (counts) counts->clear();
  for (size_t c = 0; c < learned.size(); ++c) {
    learned[c].cls.name = "class" + std::to_string(c);
    out.push_back(learned[c].cls);
    if (counts) counts->push_back(learned[c].count);
  }
  return out;
}

std::vector<double> matchToReference(std::vector<ColourClass>& learned, const std::vector<ColourClass>& reference,
                                     std::vector<int>* counts) {
  if (learned.size() != reference.size())
    throw std::invalid_argument("learned " + std::to_string(learned.size()) + " classes but the reference has " +
                                std::to_string(reference.size()));
  const size_t n = learned.size();
  // cost[l][r]: distance of learned class l's mean sample to reference class r's nearest sample.
  std::vector<std::vector<double>> cost(n, std::vector<double>(n));
  for (size_t l = 0; l < n; ++l) {
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (const auto& s : learned[l].samples) mean += s;
    mean.normalize();
    for (size_t r = 0; r < n; ++r) {
      double best = std::numeric_limits<double>::infinity();
      for (const auto& s : reference[r].samples) best = std::min(best, (s - mean).norm());
      cost[l][r] = best;
    }
  }
  // Best assignment: every permutation for up to 8 classes, else greedy by cost.
  std::vector<size_t> assign(n);  // reference r <- learned assign[r]
  std::iota(assign.begin(), assign.end(), 0);
  if (n <= 8) {
    std::vector<size_t> perm = assign;
    double best = std::numeric_limits<double>::infinity();
    do {
      double total = 0.0;
      for (size_t r = 0; r < n; ++r) total += cost[perm[r]][r];
      if (total < best) {
        best = total;
        assign = perm;
      }
    } while (std::next_permutation(perm.begin(), perm.end()));
  } else {
    std::vector<bool> used_l(n, false), used_r(n, false);
    for (size_t step = 0; step < n; ++step) {
      double best = std::numeric_limits<double>::infinity();
      size_t bl = 0, br = 0;
      for (size_t l = 0; l < n; ++l)
        for (size_t r = 0; r < n; ++r)
          if (!used_l[l] && !used_r[r] && cost[l][r] < best) {
            best = cost[l][r];
            bl = l;
            br = r;
          }
      used_l[bl] = used_r[br] = true;
      assign[br] = bl;
    }
  }
  std::vector<ColourClass> ordered(n);
  std::vector<double> distances(n);
  std::vector<int> ordered_counts;
  for (size_t r = 0; r < n; ++r) {
    ordered[r] = learned[assign[r]];
    ordered[r].name = reference[r].name;
    distances[r] = cost[assign[r]][r];
    if (counts && counts->size() == n) ordered_counts.push_back((*counts)[assign[r]]);
  }
  learned.swap(ordered);
  if (counts && counts->size() == n) counts->swap(ordered_counts);
  return distances;
}

}  // namespace core
}  // namespace mirror_mocap
