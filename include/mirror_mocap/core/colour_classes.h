// Marker colour classes (config/colours.yaml) and the 1-NN pixel colour classifier of the paper
// (§4.1): a bright pixel belongs to the class holding the nearest colour sample in normalised
// colour space (nR, nG, nB) = (R, G, B) / sqrt(R² + G² + B²).
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include <cstdint>
#include <string>
#include <vector>

namespace mirror_mocap {
namespace core {

struct ColourClass {
  std::string name;
  std::vector<Eigen::Vector3d> samples;  // unit-length normalised (nR, nG, nB)
};

// At most 255 classes: a class index fits a byte and kNoColourClass marks "none".
constexpr std::uint8_t kNoColourClass = 255;

// Unit-length normalised colour of (r, g, b); zero for black.
Eigen::Vector3d normalisedColour(double r, double g, double b);

// Reads a colours file (YAML):
//   classes:
//     - name: pink
//       samples:
//         - [0.85, 0.30, 0.43]     # r, g, b; any non-negative, non-zero scale (normalised on load)
// Throws std::runtime_error naming the file and the key on a missing/unknown key, no classes, a
// class without samples, a sample that is not 3 finite non-negative numbers or is all zero, a
// duplicate class name, or more than 254 classes.
std::vector<ColourClass> loadColourClasses(const std::string& path);
// Writes a file loadColourClasses reads back (samples with the digits that read back to the same
// doubles), with `comment` as comment lines on top. Throws on I/O errors.
void saveColourClasses(const std::vector<ColourClass>& classes, const std::string& path, const std::string& comment = "");

// Brute-force 1-NN over all samples: the reference the lookup table is tested against.
// Returns the class index, or kNoColourClass for black. Optionally the squared distances to the
// nearest sample and to the nearest sample of any other class.
std::uint8_t nearestColourClass(const std::vector<ColourClass>& classes, const Eigen::Vector3d& normalised,
                                double* nearest_sq = nullptr, double* other_class_sq = nullptr);

// The 1-NN classifier as a lookup table over quantised chromaticity. 1-NN in normalised colour is
// scale invariant, so it depends only on the chromaticity (r, g) = (R, G) / (R + G + B); the table
// holds the 1-NN class of each chromaticity cell's centre, so a lookup equals brute-force 1-NN up
// to the cell size (1/kBins in chromaticity). Per pixel: one table read for 1/(R+G+B), two
// multiplies, one table read for the class.
class ColourLookup {
 public:
  // Chromaticity cells per axis: a 16.6 KiB table that stays in L1 (finer cells make a table that
  // does not, which slows extraction without changing its accuracy on the simulator).
  static constexpr int kBins = 128;

  ColourLookup() = default;
  // Throws std::invalid_argument for no classes, a class without samples or more than 254 classes.
  explicit ColourLookup(const std::vector<ColourClass>& classes);

  int numClasses() const { return num_classes_; }

  // Chromaticity cell of an 8-bit colour (r + g + b > 0): u = floor(kBins r / (r+g+b)) up to the
  // fixed-point reciprocal's rounding (r * inv <= kBins 2^kShift since r <= r+g+b: no overflow),
  // same for v with g; u, v in 0..kBins.
  void cell(unsigned r, unsigned g, unsigned b, unsigned* u, unsigned* v) const {
    const std::uint32_t inv = reciprocal_[r + g + b];
    *u = (r * inv) >> kShift;
    *v = (g * inv) >> kShift;
  }
  // Normalised colour at the centre of a cell (what the table classified).
  static Eigen::Vector3d cellCentreColour(unsigned u, unsigned v);

  std::uint8_t classify(unsigned r, unsigned g, unsigned b) const {
    unsigned u, v;
    cell(r, g, b, &u, &v);
    return table_[u * (kBins + 1) + v];
  }

  // The tables classify() reads, for SIMD code doing the same integer arithmetic (extraction's
  // pixel pass): the class table may be read up to 3 bytes past its last cell (4-byte gathers).
  static constexpr int kShift = 22;
  const std::uint32_t* reciprocalTable() const { return reciprocal_.data(); }
  const std::uint8_t* classTable() const { return table_.data(); }

 private:
  int num_classes_ = 0;
  std::vector<std::uint32_t> reciprocal_;  // index r+g+b in 0..765: floor(kBins 2^kShift / s)
  std::vector<std::uint8_t> table_;        // (kBins+1)^2 (+3 padding): u or v reach kBins for pure red/green
};

// ---- Learning classes from footage (train_colours) --------------------------------------------

// Appends the normalised colour of every pixel of a BGR image whose brightest channel reaches
// threshold (0..1 of 255), taking every `stride`-th such pixel.
void collectBrightColours(const cv::Mat& bgr, double threshold, int stride, std::vector<Eigen::Vector3f>& out);

struct ColourLearningOptions {
  int num_classes = 4;
  int samples_per_class = 6;  // each class's pixels are clustered again into this many samples
  unsigned seed = 1;
  int attempts = 5;  // k-means restarts (k-means++ seeding); the most compact is kept
};
// Clusters normalised colours into num_classes classes with k-means (k-means++ seeding) and gives
// each class samples_per_class samples (k-means within the class). Classes are ordered by hue
// (atan2 of the opponent colour axes) and named class0, class1, ...; per class the number of
// colours it got is written to counts if given. Throws std::invalid_argument when there are fewer
// colours than num_classes * samples_per_class or the options are out of range.
std::vector<ColourClass> learnColourClasses(const std::vector<Eigen::Vector3f>& colours, const ColourLearningOptions& options,
                                            std::vector<int>* counts = nullptr);

// Reorders and renames learned classes to an existing file's classes (same count): the assignment
// minimising the summed distance between each learned class's mean and the reference class's
// nearest sample. Returns, per reference class, that distance. Throws on a count mismatch.
std::vector<double> matchToReference(std::vector<ColourClass>& learned, const std::vector<ColourClass>& reference,
                                     std::vector<int>* counts = nullptr);

}  // namespace core
}  // namespace mirror_mocap
