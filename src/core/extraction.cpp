#include "mirror_mocap/core/extraction.h"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <stdexcept>

#include "extraction_pixels.h"

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace mirror_mocap {
namespace core {

namespace {

// One run's sums (row y) into its component, for both pixel passes; the odd rows' share only on
// odd rows (a branch that changes once a row: the runs of a row come one after another).
inline void addRunSums(MarkerExtractor::Component& c, std::int64_t y, std::int64_t sw, std::int64_t swx, std::int64_t swxx,
                       std::int64_t si, std::int32_t area) {
  c.sum_w += sw;
  c.sum_wx += swx;
  c.sum_wy += sw * y;
  c.sum_wxx += swxx;
  c.sum_wyy += sw * y * y;
  c.sum_wxy += swx * y;
  c.sum_i += si;
  c.area += area;
  if (y & 1) {
    c.sum_w_odd += sw;
    c.sum_wx_odd += swx;
    c.sum_wy_odd += sw * y;
  }
}

}  // namespace

bool pixelFormatFromEncoding(const std::string& encoding, PixelFormat* format) {
  if (encoding == "bgr8")
    *format = PixelFormat::Bgr8;
  else if (encoding == "rgb8")
    *format = PixelFormat::Rgb8;
  else if (encoding == "bgra8")
    *format = PixelFormat::Bgra8;
  else if (encoding == "rgba8")
    *format = PixelFormat::Rgba8;
  else
    return false;
  return true;
}

int channelsOf(PixelFormat format) { return (format == PixelFormat::Bgr8 || format == PixelFormat::Rgb8) ? 3 : 4; }

void validate(const ExtractionParams& params) {
  if (!(params.brightness_threshold > 0.0 && params.brightness_threshold <= 1.0))
    throw std::invalid_argument("brightness_threshold must be in (0, 1], got " + std::to_string(params.brightness_threshold));
  if (params.min_area < 1) throw std::invalid_argument("min_area must be >= 1, got " + std::to_string(params.min_area));
  if (!(std::isfinite(params.merge_distance) && params.merge_distance >= 0.0))
    throw std::invalid_argument("merge_distance must be finite and >= 0, got " + std::to_string(params.merge_distance));
  if (!(std::isfinite(params.split_distance) && params.split_distance >= 0.0))
    throw std::invalid_argument("split_distance must be finite and >= 0, got " + std::to_string(params.split_distance));
}

int MarkerExtractor::thresholdLevel() const {
  return std::clamp(static_cast<int>(std::ceil(params_.brightness_threshold * 255.0 - 1e-9)), 1, 255);
}

MarkerExtractor::MarkerExtractor(const std::vector<ColourClass>& classes, const RigConfig& rig, const ExtractionParams& params)
    : classes_(classes), lookup_(classes), rig_(rig) {
  setParams(params);
}

const char* MarkerExtractor::pixelPassTarget() { return core::pixelPassTarget(); }

void MarkerExtractor::setParams(const ExtractionParams& params) {
  validate(params);
  params_ = params;
}

// The first pixel at or after column x whose brightest colour channel reaches the threshold, or
// width when there is none.
template <int kChannels>
static inline int nextBrightPixel(const std::uint8_t* row, int x, int width, int threshold) {
  int offset = x * kChannels;
#if defined(__SSE2__)
  // 64 bytes at a time while no colour byte reaches the threshold (alpha bytes masked out; offsets
  // stay pixel-aligned for 4 channels), then the first bright byte of 16.
  const int bytes = width * kChannels;
  const __m128i thr = _mm_set1_epi8(static_cast<char>(threshold));
  const __m128i colour_bytes = kChannels == 4 ? _mm_set1_epi32(0x00FFFFFF) : _mm_set1_epi8(-1);
  auto load = [&](int at) { return _mm_and_si128(_mm_loadu_si128(reinterpret_cast<const __m128i*>(row + at)), colour_bytes); };
  auto bright_bytes = [&](__m128i v) {
    return static_cast<unsigned>(_mm_movemask_epi8(_mm_cmpeq_epi8(_mm_max_epu8(v, thr), v)));
  };
  for (; offset + 64 <= bytes; offset += 64) {
    const __m128i v0 = load(offset), v1 = load(offset + 16), v2 = load(offset + 32), v3 = load(offset + 48);
    if (bright_bytes(_mm_max_epu8(_mm_max_epu8(v0, v1), _mm_max_epu8(v2, v3)))) break;
  }
  for (; offset + 16 <= bytes; offset += 16) {
    const unsigned mask = bright_bytes(load(offset));
    if (mask) return (offset + __builtin_ctz(mask)) / kChannels;
  }
  // The pixel holding `offset` may be partly checked: check it whole.
  x = offset / kChannels;
#endif
  for (; x < width; ++x) {
    const std::uint8_t* p = row + x * kChannels;
    if (std::max(p[0], std::max(p[1], p[2])) >= threshold) return x;
  }
  return width;
}

namespace {

// The scalar reference of the pixel pass: each pixel read from the image and classified on its own.
template <int kChannels, int kR, int kG, int kB>
class ScalarRowPixels {
 public:
  ScalarRowPixels(const cv::Mat& image, const ColourLookup& lookup, int threshold)
      : image_(image), lookup_(lookup), width_(image.cols), threshold_(threshold) {}
  void start(int y) { row_ = image_.ptr<std::uint8_t>(y); }
  int next(int x) const { return nextBrightPixel<kChannels>(row_, x, width_, threshold_); }
  // False for a dark pixel; else its brightest channel and class.
  bool pixel(int x, int* intensity, int* cls) const {
    const std::uint8_t* p = row_ + x * kChannels;
    const unsigned r = p[kR], g = p[kG], b = p[kB];
    *intensity = static_cast<int>(std::max(r, std::max(g, b)));
    if (*intensity < threshold_) return false;
    *cls = lookup_.classify(r, g, b);
    return true;
  }

 private:
  const cv::Mat& image_;
  const ColourLookup& lookup_;
  const int width_, threshold_;
  const std::uint8_t* row_ = nullptr;
};

}  // namespace

template <class RowPixels>
void MarkerExtractor::label(const cv::Mat& image, RowPixels&& pixels) {
  const int width = image.cols;
  const int threshold = thresholdLevel();
  std::int32_t* prev = row_a_.data() + 1;  // +1: column -1 and width exist and stay unlabelled
  std::int32_t* cur = row_b_.data() + 1;
  // Per row, the [begin, end) column ranges labelled, to clear only those.
  std::vector<std::int32_t>* prev_written = &written_a_;
  std::vector<std::int32_t>* cur_written = &written_b_;
  // Every row's runs in column order, kept for the blobs looked at again (gatherPixels): row y's
  // are runs_[row_runs_[y], row_runs_[y + 1]).
  std::size_t bright = 0;

  for (int y = 0; y < image.rows; ++y) {
    std::swap(prev, cur);
    std::swap(prev_written, cur_written);
    // The first run of the row above that may touch the next run, and the end of that row's.
    std::size_t prev_run = y > 0 ? row_runs_[y - 1] : 0;
    const std::size_t prev_end = runs_.size();
    row_runs_[y] = static_cast<std::int32_t>(runs_.size());
    for (std::size_t k = 0; k < cur_written->size(); k += 2)  // row y-2's labels
      std::fill(cur + (*cur_written)[k], cur + (*cur_written)[k + 1], -1);
    cur_written->clear();
    pixels.start(y);

    for (int x = pixels.next(0); x < width; x = pixels.next(x + 1)) {
      // A stretch of bright pixels, split into runs of one class. PCCL gives every pixel of a run
      // the run's first pixel's label (its left neighbour is labelled and of the same class), so the
      // neighbours are looked at once per run and the run's sums are added once; the y terms of
      // the moments factor out of the run. Integer sums: the same totals as pixel by pixel.
      const int stretch_begin = x;
      std::int32_t label = -1;
      int cls = -1;
      int run_begin = x;
      std::int64_t sw = 0, swx = 0, swxx = 0, si = 0;
      std::int32_t area = 0;
      auto flush = [&]() {
        addRunSums(components_[label >> 8], y, sw, swx, swxx, si, area);
        // The runs of the row above within columns run_begin-1 .. x touch this one: another
        // label of its class among them is noted (a run at a time, off the per-pixel path).
        while (prev_run < prev_end && runs_[prev_run].end < run_begin) ++prev_run;
        for (std::size_t q = prev_run; q < prev_end && runs_[q].begin <= x; ++q) {
          const std::int32_t other = runs_[q].label;
          if ((other & 0xFF) == cls && other != label) noteTouching(label >> 8, other >> 8);
        }
        runs_.push_back({run_begin, x, label});
      };
      for (; x < width; ++x) {
        int intensity, pixel_class;
        if (!pixels.pixel(x, &intensity, &pixel_class)) break;
        if (pixel_class != cls) {
          if (label >= 0) flush();
          cls = pixel_class;
          run_begin = x;
          sw = swx = swxx = si = 0;
          area = 0;
          // PCCL: join the first preceding neighbour of the same class (the others of the class
          // are noted as touching). Row buffers hold id * 256 + class (-1: none, whose low byte
          // 255 matches no class), so the neighbours' classes are compared without touching the
          // components.
          // Selected without branches (the neighbour that matches is unpredictable), the first in
          // order last so that it wins.
          const std::int32_t n0 = cur[x - 1], n1 = prev[x - 1], n2 = prev[x], n3 = prev[x + 1];
          label = (n3 & 0xFF) == cls ? n3 : -1;
          label = (n2 & 0xFF) == cls ? n2 : label;
          label = (n1 & 0xFF) == cls ? n1 : label;
          label = (n0 & 0xFF) == cls ? n0 : label;
          if (label < 0) {
            label = static_cast<std::int32_t>(components_.size()) * 256 + cls;
            components_.emplace_back();
            components_.back().colour_class = static_cast<std::uint8_t>(cls);
          }
        }
        cur[x] = label;
        // Weight by brightness above the threshold: a pixel entering or leaving the blob changes
        // the centroid continuously, which avoids locking centroids to pixel centres.
        const std::int64_t w = intensity - threshold + 1;
        sw += w;
        swx += w * x;
        swxx += w * x * x;
        si += intensity;
        ++area;
      }
      flush();
      bright += static_cast<std::size_t>(x - stretch_begin);
      cur_written->push_back(stretch_begin);
      cur_written->push_back(x);
      // Pixel x is dark (or the row's end): the next search starts after it.
    }
  }
  row_runs_[image.rows] = static_cast<std::int32_t>(runs_.size());
  stats_.bright_pixels = bright;
  stats_.components = components_.size();
}

namespace {

// The index of the first bit set after bit i (one is: the end's).
inline int nextRunStart(const std::uint64_t* bits, int i) {
  int k = i + 1;
  std::uint64_t word = bits[k >> 6] >> (k & 63);
  while (word == 0) {
    k = (k | 63) + 1;
    word = bits[k >> 6];
  }
  return k + static_cast<int>(__builtin_ctzll(word));
}

const MarkerExtractor::Component kNoSums{};

// A sum of a run known modulo 2^32 (`low`) and to lie in [lo, lo + range] with range < 2^32.
inline std::int64_t sumFromBounds(std::uint32_t low, std::uint64_t lo) {
  return static_cast<std::int64_t>(lo + static_cast<std::uint32_t>(low - static_cast<std::uint32_t>(lo)));
}

}  // namespace

// The SIMD pass's labelling: the same components, runs and touching pairs as label() (the
// scalar reference), built from the bright pixels of a block of rows at a time
// (extraction_pixels.h), a run at a time from the run starts the pixel pass marks, instead of
// from the image pixel by pixel. With AVX-512 a run's sums come from the prefix sums at its ends
// (no branch on its length). PCCL's choices at a run's first pixel need no label rows: its left
// neighbour is dark (a stretch's start) or of another class (a run's start within a stretch), so
// the label is that of the first same-class run of the row above over columns x-1 .. x+1; runs
// of a row are disjoint and ordered, so the first such run is the one covering the first of those
// columns of the class.
void MarkerExtractor::labelBlocks(const cv::Mat& image, PixelFormat format) {
  const int width = image.cols;
  const int threshold = thresholdLevel();
  const int channels = channelsOf(format);
  const int red = format == PixelFormat::Rgb8 || format == PixelFormat::Rgba8 ? 0 : 2;
  const PixelRowTables tables{lookup_.reciprocalTable(), lookup_.classTable(), ColourLookup::kShift, ColourLookup::kBins};
  // Rows per block: the block's bright pixels stay in the caches between the two passes; fewer
  // when rows are so long that a block's byte offsets would not fit 31 bits.
  const int block_rows = static_cast<int>(std::clamp<std::size_t>((std::size_t{1} << 31) / (image.step[0] + 1) - 1,
                                                                  std::size_t{1}, static_cast<std::size_t>(kBlockRows)));
  const std::size_t size = pixelBlockBufferSize(width, block_rows);
  // Each list with one entry before it (read, any value) and room for whole vectors after it.
  const std::size_t lead = 16;
  if (block_columns_.size() < 2 * (size + lead)) block_columns_.resize(2 * (size + lead));
  if (block_bytes_.size() < 5 * (size + lead)) block_bytes_.resize(5 * (size + lead));
  if (block_sums_.size() < 3 * size) block_sums_.resize(3 * size);
  block_run_starts_.resize(size / 64 + 2);
  block_row_end_.resize(block_rows);
  std::uint8_t* bytes = block_bytes_.data() + lead;
  const BrightPixels bright{block_columns_.data() + lead,
                            bytes,
                            bytes + (size + lead),
                            bytes + 2 * (size + lead),
                            block_columns_.data() + (size + lead) + lead,
                            bytes + 3 * (size + lead),
                            bytes + 4 * (size + lead),
                            block_row_end_.data(),
                            block_run_starts_.data(),
                            block_sums_.data(),
                            block_sums_.data() + size,
                            block_sums_.data() + 2 * size};
  const std::int64_t intensity_offset = threshold - 1;  // intensity = w + threshold - 1
  const bool prefix_sums = pixelPassPrefixSums();
  std::size_t bright_count = 0;
  for (int y0 = 0; y0 < image.rows; y0 += block_rows) {
    const int rows = std::min(block_rows, image.rows - y0);
    // The next block's rows are fetched while this one's runs are built (no image read then).
    const int next_rows = std::min(block_rows, image.rows - y0 - rows);
    brightPixelsOfBlock(image.ptr<std::uint8_t>(y0), image.step[0], rows, width, channels, red, threshold, next_rows, tables,
                        bright);
    int i = 0;
    for (int r = 0; r < rows; ++r) {
      const int y = y0 + r;
      const int row_end = bright.row_end[r];
      bright_count += static_cast<std::size_t>(row_end - i);
      // The first run of the row above that may touch the next run, and the end of that row's.
      std::size_t prev_run = y > 0 ? row_runs_[y - 1] : 0;
      const std::size_t prev_end = runs_.size();
      row_runs_[y] = static_cast<std::int32_t>(runs_.size());
      while (i < row_end) {
        const int next = nextRunStart(bright.run_starts, i);
        const int length = next - i;
        const int run_begin = bright.columns[i], run_end = run_begin + length;
        const int cls = bright.classes[i];
        // The run's sums: exact modulo 2^32 from the prefix sums, and exact when their bounds
        // (the run's first and last column) lie less than 2^32 apart; else pixel by pixel.
        std::int64_t sw = 0, swx = 0, swxx = 0;
        bool summed = false;
        if (prefix_sums) {
          sw = static_cast<std::uint32_t>(bright.sum_w[next] - bright.sum_w[i]);
          const std::uint64_t first = static_cast<std::uint64_t>(run_begin), last = static_cast<std::uint64_t>(run_end - 1);
          if (last < 65536 && (last * last - first * first) * static_cast<std::uint64_t>(sw) < (std::uint64_t{1} << 32)) {
            swx = sumFromBounds(bright.sum_wx[next] - bright.sum_wx[i], first * static_cast<std::uint64_t>(sw));
            swxx = sumFromBounds(bright.sum_wxx[next] - bright.sum_wxx[i], first * first * static_cast<std::uint64_t>(sw));
            summed = true;
          }
        }
        if (!summed) {
          sw = swx = swxx = 0;
          for (int k = i; k < next; ++k) {
            const std::int64_t x = bright.columns[k], w = bright.intensity[k] - intensity_offset;
            sw += w;
            swx += w * x;
            swxx += w * x * x;
          }
        }
        // PCCL: the first run of the row above over columns x-1 .. x+1 of the class, else a new
        // component; the row above's other runs of the class over its columns touch it.
        while (prev_run < prev_end && runs_[prev_run].end < run_begin) ++prev_run;
        std::int32_t label = -1;
        for (std::size_t q = prev_run; q < prev_end && runs_[q].begin <= run_begin + 1; ++q) {
          if ((runs_[q].label & 0xFF) == cls) {
            label = runs_[q].label;
            break;
          }
        }
        if (label < 0) {
          label = static_cast<std::int32_t>(components_.size()) * 256 + cls;
          components_.push_back(kNoSums);  // copied: value-initialising one is a slow string store
          components_.back().colour_class = static_cast<std::uint8_t>(cls);
        }
        addRunSums(components_[label >> 8], y, sw, swx, swxx, sw + length * intensity_offset, length);
        for (std::size_t q = prev_run; q < prev_end && runs_[q].begin <= run_end; ++q) {
          const std::int32_t other = runs_[q].label;
          if ((other & 0xFF) == cls && other != label) noteTouching(label >> 8, other >> 8);
        }
        runs_.push_back({run_begin, run_end, label});
        i = next;
      }
    }
  }
  row_runs_[image.rows] = static_cast<std::int32_t>(runs_.size());
  stats_.bright_pixels = bright_count;
  stats_.components = components_.size();
}

void MarkerExtractor::extract(const cv::Mat& image, PixelFormat format, BlobFrame& out) {
  if (image.empty()) throw std::invalid_argument("empty image");
  const int channels = channelsOf(format);
  if (image.type() != CV_MAKETYPE(CV_8U, channels))
    throw std::invalid_argument("image type does not match the pixel format (expected 8-bit, " + std::to_string(channels) +
                                " channels, got " + std::to_string(image.channels()) + " channels of depth " +
                                std::to_string(image.depth()) + ")");
  stats_ = Stats();
  image_height_ = image.rows;
  image_width_ = image.cols;
  components_.clear();
  components_.reserve(4096);
  touching_.clear();
  runs_.clear();
  row_runs_.resize(image.rows + 1);
  const int threshold = thresholdLevel();
  if (pixel_pass_ == PixelPass::Simd) {
    labelBlocks(image, format);
  } else {
    row_a_.assign(image.cols + 2, -1);
    row_b_.assign(image.cols + 2, -1);
    written_a_.clear();
    written_b_.clear();
    switch (format) {
      case PixelFormat::Bgr8: label(image, ScalarRowPixels<3, 2, 1, 0>(image, lookup_, threshold)); break;
      case PixelFormat::Rgb8: label(image, ScalarRowPixels<3, 0, 1, 2>(image, lookup_, threshold)); break;
      case PixelFormat::Bgra8: label(image, ScalarRowPixels<4, 2, 1, 0>(image, lookup_, threshold)); break;
      case PixelFormat::Rgba8: label(image, ScalarRowPixels<4, 0, 1, 2>(image, lookup_, threshold)); break;
    }
  }
  out.image_width = image.cols;
  out.image_height = image.rows;
  joinTouching();
  mergeAndMeasure(image, format, out);
}

void MarkerExtractor::noteTouching(std::int32_t component, std::int32_t other) {
  const std::pair<std::int32_t, std::int32_t> pair(component, other);
  if (touching_.empty() || touching_.back() != pair) touching_.push_back(pair);
}

namespace {

// Merge buckets: bands of columns this many merge distances wide (the cost is flat around it),
// at most this many, once a window of rows holds this many entries on average. With fewer, one
// band: sorting into the buckets would cost more than it saves (a 300-marker face at 720x480).
constexpr double kMergeBandWidth = 4.0;
constexpr int kMaxMergeBands = 512;
constexpr double kMinEntriesForBands = 24.0;

void addSums(MarkerExtractor::Component& s, const MarkerExtractor::Component& t) {
  s.sum_w += t.sum_w;
  s.sum_wx += t.sum_wx;
  s.sum_wy += t.sum_wy;
  s.sum_wxx += t.sum_wxx;
  s.sum_wyy += t.sum_wyy;
  s.sum_wxy += t.sum_wxy;
  s.sum_i += t.sum_i;
  s.sum_w_odd += t.sum_w_odd;
  s.sum_wx_odd += t.sum_wx_odd;
  s.sum_wy_odd += t.sum_wy_odd;
  s.area += t.area;
}

// Two equal discs a distance s apart have, along their axis, the variance of one disc plus
// (s/2)^2, across it that of one disc: s = 2 sqrt(l1 - l2) from the covariance's eigenvalues.
struct TwoDiscShape {
  double separation;  // pixels
  double angle;       // of the major axis, radians from +x
};

// The angle (an atan2) only when asked: every blob's separation is looked at, few blobs are split.
TwoDiscShape twoDiscShapeOf(const MarkerExtractor::Component& c, bool with_angle) {
  const double w = static_cast<double>(c.sum_w);
  const double x = c.sum_wx / w, y = c.sum_wy / w;
  const double cxx = c.sum_wxx / w - x * x, cyy = c.sum_wyy / w - y * y, cxy = c.sum_wxy / w - x * y;
  const double half_diff = 0.5 * (cxx - cyy), root = std::sqrt(half_diff * half_diff + cxy * cxy);
  return {2.0 * std::sqrt(2.0 * root),  // l1 - l2 = 2 root
          with_angle ? 0.5 * std::atan2(2.0 * cxy, cxx - cyy) : 0.0};
}

// True when the fields of interlaced video explain a blob's elongation: its odd and even rows'
// centroids lie at least half its two-disc separation apart. Two markers in one frame are sampled
// by both fields alike, whose centroids then agree to about a row.
bool isInterlacedComb(const MarkerExtractor::Component& c, double separation) {
  const std::int64_t w_even = c.sum_w - c.sum_w_odd;
  if (c.sum_w_odd == 0 || w_even == 0) return false;
  const double dx = static_cast<double>(c.sum_wx_odd) / static_cast<double>(c.sum_w_odd) -
                    static_cast<double>(c.sum_wx - c.sum_wx_odd) / static_cast<double>(w_even);
  const double dy = static_cast<double>(c.sum_wy_odd) / static_cast<double>(c.sum_w_odd) -
                    static_cast<double>(c.sum_wy - c.sum_wy_odd) / static_cast<double>(w_even);
  return dx * dx + dy * dy >= 0.25 * separation * separation;
}

int findRoot(std::vector<std::int32_t>& parent, int i) {
  while (parent[i] != i) {
    parent[i] = parent[parent[i]];
    i = parent[i];
  }
  return i;
}

}  // namespace

// Joins the components that PCCL noted touching (union-find), so that each connected same-class
// region is one component, in the order of its first label.
void MarkerExtractor::joinTouching() {
  const int n = static_cast<int>(components_.size());
  joined_of_label_.resize(n);
  std::iota(joined_of_label_.begin(), joined_of_label_.end(), 0);
  if (touching_.empty()) return;
  parent_.resize(n);
  std::iota(parent_.begin(), parent_.end(), 0);
  for (const auto& [a, b] : touching_) {
    const int ra = findRoot(parent_, a), rb = findRoot(parent_, b);
    if (ra != rb) parent_[std::max(ra, rb)] = std::min(ra, rb);
  }
  int kept = 0;
  index_.assign(n, -1);
  for (int i = 0; i < n; ++i) {
    const int r = findRoot(parent_, i);
    if (r == i) {
      index_[i] = kept;
      components_[kept++] = components_[i];
    } else {
      addSums(components_[index_[r]], components_[i]);  // the root is earlier: already kept
    }
    joined_of_label_[i] = index_[r];
  }
  stats_.joined = static_cast<std::size_t>(n - kept);
  components_.resize(kept);
}

void MarkerExtractor::measure(Merged& m) const {
  m.x = static_cast<double>(m.sums.sum_wx) / static_cast<double>(m.sums.sum_w);
  m.y = static_cast<double>(m.sums.sum_wy) / static_cast<double>(m.sums.sum_w);
  View v;
  m.view = rig_.viewOf(m.x, m.y, &v) ? static_cast<int>(v) : -1;
}

// One merge pass: unions same-class, same-view entries closer than d, returns how many were
// absorbed. Which entries merge, the merged sums and their order (by first member) do not depend
// on the order pairs are found in. Merging is in place: an absorbed entry stays where it is, dead,
// until the passes end (mergeAndMeasure), so that a later pass costs what its few merged entries
// need, not a copy and a sort of every entry.
std::size_t MarkerExtractor::mergePass(double d, bool first) {
  std::vector<Merged>& items = merged_;
  const int n = static_cast<int>(items.size());
  const int rows = std::max(image_height_, 1);
  // Buckets: group (class and view: only equal groups merge), then a band of columns at least d
  // wide, so that an entry meets only its own band and the two beside it, not every entry of its
  // rows across the face (where markers crowd, many).
  const int columns = std::max(image_width_, 1);
  // Rows are whole pixels; a reach beyond the image's rows reaches every row (and the cast stays
  // defined however large d is).
  const int row_reach = static_cast<int>(std::min(std::floor(d), static_cast<double>(rows))) + 1;
  if (first) {  // the later passes look up the first pass's keys: the same bands
    const double entries_in_reach = static_cast<double>(n) * row_reach / rows;
    merge_bands_ = entries_in_reach < kMinEntriesForBands
                       ? 1
                       : std::clamp(static_cast<int>(columns / (kMergeBandWidth * std::max(d, 1.0))), 1, kMaxMergeBands);
  }
  const int bands = merge_bands_;
  const double band_width = static_cast<double>(columns) / bands;
  const int buckets = 4 * (lookup_.numClasses() + 1) * bands;
  auto rowOf = [rows](double y) { return std::clamp(static_cast<int>(y), 0, rows - 1); };
  auto keyOf = [&](int i) {
    const Merged& m = items[i];
    const int band = std::clamp(static_cast<int>(m.x / band_width), 0, bands - 1);
    return MergeKey{m.y, m.x, (m.sums.colour_class * 4 + m.view + 1) * bands + band, rowOf(m.y), i};
  };
  const double d2 = d * d;
  absorbed_.clear();
  auto tryUnion = [&](const MergeKey& a, const MergeKey& b) {
    const double dx = a.x - b.x, dy = a.y - b.y;
    if (dx * dx + dy * dy >= d2) return;
    const int ra = findRoot(parent_, a.index), rb = findRoot(parent_, b.index);
    if (ra == rb) return;
    parent_[std::max(ra, rb)] = std::min(ra, rb);
    absorbed_.push_back(std::max(ra, rb));
  };
  // Entries [begin, end) of a list ordered by row whose rows lie within reach of `row`.
  auto rowsNear = [row_reach](const std::vector<MergeKey>& list, int begin, int end, int row) {
    return std::lower_bound(list.begin() + begin, list.begin() + end, row - row_reach,
                            [](const MergeKey& k, int r) { return k.row < r; }) -
           list.begin();
  };
  if (first) {
    // Every entry, ordered by bucket, then pixel row (two stable counting sorts), packed tight:
    // the scan touches only the few entries of the buckets beside within d rows. Kept for the
    // later passes: an entry that has not merged since is still where its key says.
    parent_.resize(n);
    std::iota(parent_.begin(), parent_.end(), 0);
    moved_.assign(n, 0);
    changed_.clear();
    keys_.resize(n);
    keys_by_row_.resize(n);
    counts_.assign(std::max(rows, buckets) + 1, 0);
    for (int i = 0; i < n; ++i) ++counts_[rowOf(items[i].y) + 1];
    for (int r = 0; r < rows; ++r) counts_[r + 1] += counts_[r];
    for (int i = 0; i < n; ++i) keys_by_row_[counts_[rowOf(items[i].y)]++] = keyOf(i);
    std::fill(counts_.begin(), counts_.begin() + buckets + 1, 0);
    for (const MergeKey& k : keys_by_row_) ++counts_[k.bucket + 1];
    for (int b = 0; b < buckets; ++b) counts_[b + 1] += counts_[b];
    bucket_begin_.assign(counts_.begin(), counts_.begin() + buckets + 1);
    for (const MergeKey& k : keys_by_row_) keys_[counts_[k.bucket]++] = k;
    // All are new: each pair once, from its earlier entry in its bucket, or from the entry in the
    // band to the left. The next band's entries within reach begin at `next`, which only moves on
    // as the rows do.
    for (int bucket = 0; bucket < buckets; ++bucket) {
      const int begin = bucket_begin_[bucket], end = bucket_begin_[bucket + 1];
      const bool has_next = (bucket + 1) % bands != 0;
      int next = has_next ? end : 0;
      const int next_end = has_next ? bucket_begin_[bucket + 2] : 0;
      for (int i = begin; i < end; ++i) {
        const MergeKey& a = keys_[i];
        for (int j = i + 1; j < end && keys_[j].row - a.row <= row_reach; ++j) tryUnion(a, keys_[j]);
        while (next < next_end && keys_[next].row < a.row - row_reach) ++next;
        for (int j = next; j < next_end && keys_[j].row - a.row <= row_reach; ++j) tryUnion(a, keys_[j]);
      }
    }
  } else {
    // Only pairs with an entry merged in the last pass (changed, so moved) can merge now: each
    // such entry meets the unmoved entries through the first pass's keys and the moved ones
    // (every entry that has merged, at its present centroid) through their own ordered keys.
    moved_keys_.clear();
    for (const std::int32_t i : moved_list_) {
      if (!dead_[i]) moved_keys_.push_back(keyOf(i));
    }
    auto byBucketRow = [](const MergeKey& a, const MergeKey& b) {
      return a.bucket != b.bucket ? a.bucket < b.bucket : a.row != b.row ? a.row < b.row : a.index < b.index;
    };
    std::sort(moved_keys_.begin(), moved_keys_.end(), byBucketRow);
    for (const std::int32_t i : changed_) {
      const MergeKey a = keyOf(i);
      const int band = a.bucket % bands;
      for (int bucket = a.bucket - (band > 0 ? 1 : 0); bucket <= a.bucket + (band + 1 < bands ? 1 : 0); ++bucket) {
        const int end = bucket_begin_[bucket + 1];
        for (int j = static_cast<int>(rowsNear(keys_, bucket_begin_[bucket], end, a.row));
             j < end && keys_[j].row - a.row <= row_reach; ++j) {
          const std::int32_t b = keys_[j].index;
          if (!dead_[b] && !moved_[b]) tryUnion(a, keys_[j]);
        }
        const MergeKey low{0.0, 0.0, bucket, a.row - row_reach, -1};
        for (auto it = std::lower_bound(moved_keys_.begin(), moved_keys_.end(), low, byBucketRow);
             it != moved_keys_.end() && it->bucket == bucket && it->row - a.row <= row_reach; ++it) {
          if (it->index != i) tryUnion(a, *it);
        }
      }
    }
  }
  for (const std::int32_t i : changed_) items[i].changed = false;
  changed_.clear();
  if (absorbed_.empty()) return 0;
  // Each entry absorbed now adds its sums (from before this pass) to its new root, which has
  // moved and is changed for the next pass.
  for (const std::int32_t x : absorbed_) {
    const int r = findRoot(parent_, x);
    addSums(items[r].sums, items[x].sums);
    dead_[x] = 1;
    if (!items[r].changed) {
      items[r].changed = true;
      changed_.push_back(r);
      if (!moved_[r]) moved_list_.push_back(r);
      moved_[r] = 1;
    }
  }
  for (const std::int32_t r : changed_) measure(items[r]);
  return absorbed_.size();
}

namespace {

// Channel indices of red, green and blue in a pixel format (the run-time twin of label()'s
// template arguments, for the few pixels looked at again).
struct ChannelOrder {
  int r, g, b;
};
ChannelOrder channelOrderOf(PixelFormat format) {
  return format == PixelFormat::Rgb8 || format == PixelFormat::Rgba8 ? ChannelOrder{0, 1, 2} : ChannelOrder{2, 1, 0};
}

// A dip between two peaks of a row's profile below this share of the lower peak separates two
// markers. Overlapping markers add their brightness where they overlap, so the dip between them is
// shallow; the smoothed profile of one marker has none, so a dip just below the peak is enough.
constexpr double kRowDip = 0.95;
constexpr double kRowBin = 0.5;  // pixels along the axis
// The profile is smoothed over this many bins each side (a triangle): pixel rows cross an oblique
// axis unevenly, which would otherwise make peaks of their own.
constexpr int kRowSmoothing = 2;

}  // namespace

// The window of a blob that may be split: twice the standard deviation plus a disc radius holds a
// disc, or a row of them, whole.
MarkerExtractor::PixelWindow MarkerExtractor::splitWindow(const Merged& m) const {
  const double w = static_cast<double>(m.sums.sum_w);
  const double sd_x = std::sqrt(std::max(0.0, m.sums.sum_wxx / w - m.x * m.x));
  const double sd_y = std::sqrt(std::max(0.0, m.sums.sum_wyy / w - m.y * m.y));
  // Clamped to the image before the conversion to int (defined for any value; NaN -> 0), so that
  // the window's rows and columns always lie inside the image.
  auto inside = [](double v, int last) { return v > 0.0 ? (v < last ? static_cast<int>(v) : last) : 0; };
  PixelWindow win;
  win.x0 = inside(std::floor(m.x - 2.0 * sd_x - 2.0), image_width_ - 1);
  win.x1 = inside(std::ceil(m.x + 2.0 * sd_x + 2.0), image_width_ - 1);
  win.y0 = inside(std::floor(m.y - 2.0 * sd_y - 2.0), image_height_ - 1);
  win.y1 = inside(std::ceil(m.y + 2.0 * sd_y + 2.0), image_height_ - 1);
  return win;
}

void MarkerExtractor::collectSplitRuns() {
  // One pass over the runs of the rows some window covers, each run to its blob's list when that
  // blob is to be looked at again: a blob's runs in row order, found without searching each row
  // or passing the runs of the markers beside it (many, where markers crowd).
  const int slots = static_cast<int>(split_windows_.size());
  split_run_begin_.assign(slots + 1, 0);
  split_runs_.clear();
  if (slots == 0) return;
  row_covered_.assign(image_height_, 0);
  for (const PixelWindow& win : split_windows_) std::fill(row_covered_.begin() + win.y0, row_covered_.begin() + win.y1 + 1, 1);
  // Each PCCL label's slot once, so that a run costs one lookup, not three dependent ones.
  split_slot_of_label_.resize(joined_of_label_.size());
  for (std::size_t label = 0; label < joined_of_label_.size(); ++label) {
    split_slot_of_label_[label] = split_slot_[merged_of_joined_[joined_of_label_[label]]];
  }
  unsorted_runs_.clear();
  for (int y = 0; y < image_height_; ++y) {
    if (!row_covered_[y]) continue;
    for (std::int32_t r = row_runs_[y]; r < row_runs_[y + 1]; ++r) {
      const std::int32_t slot = split_slot_of_label_[runs_[r].label >> 8];
      if (slot < 0) continue;
      const PixelWindow& win = split_windows_[slot];
      if (y < win.y0 || y > win.y1 || runs_[r].end <= win.x0 || runs_[r].begin > win.x1) continue;
      unsorted_runs_.push_back({slot, r, y});
      ++split_run_begin_[slot + 1];
    }
  }
  for (int k = 0; k < slots; ++k) split_run_begin_[k + 1] += split_run_begin_[k];
  split_runs_.resize(unsorted_runs_.size());
  split_fill_.assign(split_run_begin_.begin(), split_run_begin_.end() - 1);
  for (const SplitRun& sr : unsorted_runs_) split_runs_[split_fill_[sr.slot]++] = sr;  // stable: row order kept
}

void MarkerExtractor::gatherPixels(const cv::Mat& image, PixelFormat format, std::int32_t slot) {
  const ChannelOrder order = channelOrderOf(format);
  const int channels = channelsOf(format);
  const int threshold = thresholdLevel();
  const PixelWindow& win = split_windows_[slot];
  blob_pixels_.clear();
  // Only the blob's own runs: a same-class marker beside the row is a blob of its own, and its
  // pixels would make a peak (a second blob on it) or pull the row's end centre.
  for (std::int32_t k = split_run_begin_[slot]; k < split_run_begin_[slot + 1]; ++k) {
    const Run& run = runs_[split_runs_[k].run];
    const int y = split_runs_[k].y;
    const std::uint8_t* row = image.ptr<std::uint8_t>(y);
    for (int x = std::max(run.begin, win.x0), stop = std::min(run.end, win.x1 + 1); x < stop; ++x) {
      const std::uint8_t* p = row + x * channels;
      const int intensity = static_cast<int>(std::max(p[order.r], std::max(p[order.g], p[order.b])));
      blob_pixels_.push_back({static_cast<float>(x), static_cast<float>(y), static_cast<float>(intensity - threshold + 1)});
    }
  }
}

// Two touching markers, equal or not (one more face-on, better lit or less covered than the
// other): as a mixture of two equally wide markers with weights p and 1 - p a distance d apart
// along the axis, the blob's variance along the axis exceeds its variance across by p(1-p) d^2,
// and its third central moment along the axis is p(1-p)(2p-1) d^3. The parts lie at -(1-p) d and
// p d from the centroid; equal halves give the symmetric split. From the pixels, read again only
// for the blobs split: third-moment sums over the image's coordinates would overflow or cancel.
bool MarkerExtractor::splitPair(const Merged& m, double angle, double centres[4]) const {
  // One pass about the centroid of the blob's sums (the pixels' own, unless the window cut a far
  // rim pixel): raw moments about a point so near do not cancel.
  const double ux = std::cos(angle), uy = std::sin(angle);
  double w = 0.0, st = 0.0, stt = 0.0, sttt = 0.0, sn = 0.0, snn = 0.0;
  for (const BlobPixel& p : blob_pixels_) {
    const double t = (p.x - m.x) * ux + (p.y - m.y) * uy, n = (p.y - m.y) * ux - (p.x - m.x) * uy;
    const double wt = p.w * t;
    w += p.w;
    st += wt;
    stt += wt * t;
    sttt += wt * t * t;
    sn += p.w * n;
    snn += p.w * n * n;
  }
  if (!(w > 0.0)) return false;
  const double mt = st / w, mn = sn / w;
  const double along = stt / w - mt * mt, across = snn / w - mn * mn;
  const double third = sttt / w - 3.0 * mt * (stt / w) + 2.0 * mt * mt * mt;
  const double cx = m.x + mt * ux - mn * uy, cy = m.y + mt * uy + mn * ux;
  const double spread = along - across;  // p(1-p) d^2
  if (!(spread > 0.0)) return false;
  // p(1-p) = q from (2p-1)^2 = 1 - 4q: third^2 / spread^3 = (1 - 4q) / q. A pair more unequal
  // than 1 : 9 is not taken for one (a disc and a fragment, a marker and a rim).
  const double q = std::max(0.09, 1.0 / (third * third / (spread * spread * spread) + 4.0));
  const double d = std::sqrt(spread / q);
  const double p = std::clamp(0.5 * (1.0 + third / (q * d * d * d)), 0.1, 0.9);
  centres[0] = cx - (1.0 - p) * d * ux;
  centres[1] = cy - (1.0 - p) * d * uy;
  centres[2] = cx + p * d * ux;
  centres[3] = cy + p * d * uy;
  return true;
}

int MarkerExtractor::splitRow(const Merged& m, double angle, std::vector<double>* centres, std::vector<float>* areas) {
  const double ux = std::cos(angle), uy = std::sin(angle);
  along_.resize(blob_pixels_.size());
  float t_min = 1e9f, t_max = -1e9f;
  for (std::size_t i = 0; i < blob_pixels_.size(); ++i) {
    const float t = static_cast<float>((blob_pixels_[i].x - m.x) * ux + (blob_pixels_[i].y - m.y) * uy);
    along_[i] = t;
    t_min = std::min(t_min, t);
    t_max = std::max(t_max, t);
  }
  if (blob_pixels_.empty()) return 0;
  const int bins = static_cast<int>((t_max - t_min) / kRowBin) + 2;
  raw_profile_.assign(bins, 0.0);
  for (std::size_t i = 0; i < blob_pixels_.size(); ++i) {  // each pixel shared by its two nearest bins
    const BlobPixel& p = blob_pixels_[i];
    const double at = (along_[i] - t_min) / kRowBin;
    const int bin = static_cast<int>(at);
    const double frac = at - bin;
    raw_profile_[bin] += (1.0 - frac) * p.w;
    raw_profile_[bin + 1] += frac * p.w;
  }
  profile_.assign(bins, 0.0);
  for (int i = 0; i < bins; ++i)
    for (int d = -kRowSmoothing; d <= kRowSmoothing; ++d)
      if (i + d >= 0 && i + d < bins) profile_[i] += (kRowSmoothing + 1 - std::abs(d)) * raw_profile_[i + d];
  // Peaks, left to right; a peak joins the previous one when the dip between them is shallow or
  // they are closer than the split distance (the higher one stays).
  std::vector<int> peaks;
  for (int i = 0; i < bins; ++i) {
    const double left = i > 0 ? profile_[i - 1] : 0.0, right = i + 1 < bins ? profile_[i + 1] : 0.0;
    if (!(profile_[i] >= left && profile_[i] > right)) continue;
    if (!peaks.empty()) {
      const int prev = peaks.back();
      const double dip = *std::min_element(profile_.begin() + prev, profile_.begin() + i + 1);
      if (dip > kRowDip * std::min(profile_[prev], profile_[i]) || (i - prev) * kRowBin < params_.split_distance) {
        if (profile_[i] > profile_[prev]) peaks.back() = i;
        continue;
      }
    }
    peaks.push_back(i);
  }
  const int k = static_cast<int>(peaks.size());
  if (k < 3) return k;
  // Weighted k-means in the image from the peaks: each pixel to its nearest centre.
  centres->assign(2 * k, 0.0);
  for (int j = 0; j < k; ++j) {
    const double t = t_min + peaks[j] * kRowBin;
    (*centres)[2 * j] = m.x + t * ux;
    (*centres)[2 * j + 1] = m.y + t * uy;
  }
  std::vector<double> sum(3 * k);
  areas->assign(k, 0.0f);
  cluster_of_pixel_.assign(blob_pixels_.size(), -1);
  for (int iteration = 0; iteration < 4; ++iteration) {
    std::fill(sum.begin(), sum.end(), 0.0);
    std::fill(areas->begin(), areas->end(), 0.0f);
    bool reassigned = false;
    for (std::size_t i = 0; i < blob_pixels_.size(); ++i) {
      const BlobPixel& p = blob_pixels_[i];
      int best = 0;
      double best_d2 = 1e18;
      for (int j = 0; j < k; ++j) {
        const double dx = p.x - (*centres)[2 * j], dy = p.y - (*centres)[2 * j + 1];
        if (dx * dx + dy * dy < best_d2) best_d2 = dx * dx + dy * dy, best = j;
      }
      reassigned = reassigned || cluster_of_pixel_[i] != best;
      cluster_of_pixel_[i] = best;
      sum[3 * best] += p.w;
      sum[3 * best + 1] += p.w * p.x;
      sum[3 * best + 2] += p.w * p.y;
      (*areas)[best] += 1.0f;
    }
    for (int j = 0; j < k; ++j) {
      if (sum[3 * j] <= 0.0) return 0;  // an empty cluster: no row after all
      (*centres)[2 * j] = sum[3 * j + 1] / sum[3 * j];
      (*centres)[2 * j + 1] = sum[3 * j + 2] / sum[3 * j];
    }
    // The same clusters as the last iteration give the same centres, and so every iteration after
    // this one would too.
    if (!reassigned) break;
  }
  return k;
}

void MarkerExtractor::mergeAndMeasure(const cv::Mat& image, PixelFormat format, BlobFrame& out) {
  std::vector<Merged>& items = merged_;
  items.resize(components_.size());
  merged_of_joined_.resize(components_.size());
  std::iota(merged_of_joined_.begin(), merged_of_joined_.end(), 0);
  for (size_t i = 0; i < components_.size(); ++i) {
    items[i].sums = components_[i];
    items[i].changed = false;
    measure(items[i]);
  }
  // Merging moves centroids, so a merged blob may come within reach of another fragment: repeat
  // until nothing changes (two or three passes in practice).
  if (params_.merge_distance > 0.0) {
    dead_.assign(items.size(), 0);
    moved_list_.clear();
    std::size_t merged = 0;
    for (int pass = 0; pass < 8; ++pass) {
      const std::size_t unions = mergePass(params_.merge_distance, pass == 0);
      merged += unions;
      if (unions == 0) break;
    }
    stats_.merged += merged;
    if (merged > 0) {
      // The live entries, packed in their order; each joined component to its merged entry.
      index_.assign(items.size(), -1);
      std::size_t kept = 0;
      for (std::size_t i = 0; i < items.size(); ++i) {
        if (dead_[i]) continue;
        index_[i] = static_cast<std::int32_t>(kept);
        if (kept != i) items[kept] = items[i];
        ++kept;
      }
      for (std::int32_t& m : merged_of_joined_) m = index_[findRoot(parent_, m)];
      items.resize(kept);
    }
  }
  // The blobs that may hold more than one marker: elongated like two discs at least the split
  // distance apart, and not the two fields of interlaced video. Their pixels are read again.
  split_slot_.assign(items.size(), -1);
  split_windows_.clear();
  if (params_.split_distance > 0.0) {
    for (std::size_t i = 0; i < items.size(); ++i) {
      const Merged& m = items[i];
      if (m.sums.area < 2 * params_.min_area || m.view < 0) continue;
      const double separation = twoDiscShapeOf(m.sums, false).separation;
      if (separation >= params_.split_distance && !isInterlacedComb(m.sums, separation)) {
        split_slot_[i] = static_cast<std::int32_t>(split_windows_.size());
        split_windows_.push_back(splitWindow(m));
      }
    }
  }
  collectSplitRuns();
  out.blobs.clear();
  out.blobs.reserve(items.size());
  for (const Merged& m : items) {
    const std::int32_t slot = split_slot_[&m - items.data()];
    if (m.sums.area < params_.min_area) {
      ++stats_.dropped_small;
      continue;
    }
    if (m.view < 0) {
      ++stats_.outside_views;
      continue;
    }
    auto measured = [&](Blob& b) {
      b.x = m.x;
      b.y = m.y;
      b.area = static_cast<float>(m.sums.area);
      b.intensity = static_cast<float>(static_cast<double>(m.sums.sum_i) / (255.0 * m.sums.area));
      b.colour_class = m.sums.colour_class;
      b.view = static_cast<View>(m.view);
    };
    // One marker: written in place (a copy of a blob just written field by field would wait on
    // store forwarding).
    if (slot < 0) {
      measured(out.blobs.emplace_back());
      continue;
    }
    // Two or more markers?
    Blob b;
    measured(b);
    // A split part must lie in the image and in the blob's view (a thin blob along the image's
    // edge would be split past it: a fuzz finding).
    auto liesInBlobView = [&](double x, double y) {
      View v;
      return x >= 0.0 && x < out.image_width && y >= 0.0 && y < out.image_height && rig_.viewOf(x, y, &v) && v == b.view;
    };
    const TwoDiscShape shape = twoDiscShapeOf(m.sums, true);
    // A row or a pair: either way its own pixels place the parts.
    gatherPixels(image, format, slot);
    // Long enough for three touching markers? Then the pixels tell how many lie in the row.
    if (shape.separation >= 2.0 * params_.split_distance) {
      const int k = splitRow(m, shape.angle, &row_centres_, &row_areas_);
      if (k >= 3) {
        bool inside = true;
        for (int j = 0; j < k && inside; ++j) inside = liesInBlobView(row_centres_[2 * j], row_centres_[2 * j + 1]);
        if (inside) {
          for (int j = 0; j < k; ++j) {
            Blob part = b;
            part.x = row_centres_[2 * j];
            part.y = row_centres_[2 * j + 1];
            part.area = row_areas_[j];
            out.blobs.push_back(part);
          }
          ++stats_.split;
          continue;
        }
      }
    }
    double centres[4];
    if (!splitPair(m, shape.angle, centres)) {  // no pixels or no elongation seen in them: symmetric
      const double dx = 0.5 * shape.separation * std::cos(shape.angle);
      const double dy = 0.5 * shape.separation * std::sin(shape.angle);
      centres[0] = b.x - dx;
      centres[1] = b.y - dy;
      centres[2] = b.x + dx;
      centres[3] = b.y + dy;
    }
    Blob first = b, second = b;
    first.area = second.area = 0.5f * b.area;
    first.x = centres[0];
    first.y = centres[1];
    second.x = centres[2];
    second.y = centres[3];
    if (liesInBlobView(first.x, first.y) && liesInBlobView(second.x, second.y)) {
      out.blobs.push_back(first);
      out.blobs.push_back(second);
      ++stats_.split;
      continue;
    }
    out.blobs.push_back(b);
  }
}

void drawBlobs(cv::Mat& bgr, const BlobFrame& blobs, const std::vector<ColourClass>& classes) {
  static const char* kViewLetters[kNumViews] = {"F", "L", "R"};
  for (const Blob& b : blobs.blobs) {
    cv::Scalar colour(255, 255, 255);
    if (b.colour_class < classes.size() && !classes[b.colour_class].samples.empty()) {
      Eigen::Vector3d mean = Eigen::Vector3d::Zero();
      for (const auto& s : classes[b.colour_class].samples) mean += s;
      mean /= mean.maxCoeff() > 0.0 ? mean.maxCoeff() : 1.0;
      colour = cv::Scalar(255.0 * mean.z(), 255.0 * mean.y(), 255.0 * mean.x());
    }
    const double radius = std::max(3.0, std::sqrt(b.area / M_PI) + 2.0);
    // Sub-pixel drawing: 4 fractional bits.
    const cv::Point centre(static_cast<int>(std::lround(b.x * 16.0)), static_cast<int>(std::lround(b.y * 16.0)));
    cv::circle(bgr, centre, static_cast<int>(std::lround(radius * 16.0)), colour, 1, cv::LINE_AA, 4);
    const int v = static_cast<int>(b.view);
    cv::putText(bgr, v >= 0 && v < kNumViews ? kViewLetters[v] : "?",
                cv::Point(static_cast<int>(b.x + radius + 1.0), static_cast<int>(b.y - radius)), cv::FONT_HERSHEY_PLAIN, 0.7,
                colour, 1, cv::LINE_AA);
  }
}

}  // namespace core
}  // namespace mirror_mocap
