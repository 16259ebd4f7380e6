// Marker extraction (paper §4.1): camera image -> 2D marker blobs per view.
//   1. brightness threshold (pixels whose brightest channel is below it are skipped early, 16 bytes
//      at a time),
//   2. 1-NN colour class of each bright pixel in normalised colour (ColourLookup),
//   3. partial connected-component labelling (PCCL): one pass, each pixel looks only at its
//      preceding neighbours (x-1,y-1), (x,y-1), (x+1,y-1), (x-1,y) of the same class and joins the
//      first labelled one; where another label of the class touches it (the arms of a U or V
//      meeting), the pair is noted and the two components are joined after the pass,
//   4. merge components of the same class and view whose centroids are closer than the merge
//      distance (a marker diameter: joins the fields of interlaced video and fragments of a
//      marker), drop components under the minimum area,
//   5. a blob elongated like two discs at least the split distance apart (same-class markers
//      whose blurred rims touch or overlap, so that PCCL joins them) is split along its major
//      axis: in two from its second moments, or, when it is long enough for three and the
//      profile of its pixels along the axis shows three or more peaks (a row of markers at the
//      face's silhouette), into one blob per peak (weighted k-means from the peaks),
//   6. per blob: weighted sub-pixel centroid, area, mean brightness, class, view.
#pragma once

#include <opencv2/core.hpp>

#include <cstdint>
#include <string>
#include <vector>

#include "mirror_mocap/core/colour_classes.h"
#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/core/types.h"

namespace mirror_mocap {
namespace core {

// Channel order of an 8-bit image (sensor_msgs encodings bgr8, rgb8, bgra8, rgba8).
enum class PixelFormat { Bgr8, Rgb8, Bgra8, Rgba8 };
// False for any other encoding string.
bool pixelFormatFromEncoding(const std::string& encoding, PixelFormat* format);
int channelsOf(PixelFormat format);

struct ExtractionParams {
  // A pixel is bright when its brightest channel is >= this fraction of 255.
  double brightness_threshold = 0.25;
  // Merged components with fewer pixels are dropped (noise).
  int min_area = 4;
  // Same-class components of one view whose centroids are closer than this (pixels) are one marker.
  double merge_distance = 4.0;
  // A blob whose second moments look like two equal discs at least this far apart (pixels) is
  // split in two; 0 disables splitting. One disc of diameter D, however foreshortened, looks like
  // two discs less than D/2 apart (an ellipse's sqrt(a^2 - b^2) <= a <= D/2), so a little over
  // half the merge distance separates markers that overlap in the image without cutting single
  // ones (silhouette markers, foreshortened and crowded, overlap at 2.5-4 px).
  double split_distance = 2.5;
};
// Throws std::invalid_argument naming the field: threshold outside (0, 1], min_area < 1,
// merge_distance or split_distance < 0 or not finite.
void validate(const ExtractionParams& params);

class MarkerExtractor {
 public:
  // Throws std::invalid_argument on bad params or colour classes.
  MarkerExtractor(const std::vector<ColourClass>& classes, const RigConfig& rig, const ExtractionParams& params);

  void setParams(const ExtractionParams& params);  // validates
  const ExtractionParams& params() const { return params_; }
  const std::vector<ColourClass>& classes() const { return classes_; }
  const ColourLookup& lookup() const { return lookup_; }
  const RigConfig& rig() const { return rig_; }

  // Extracts the blobs of one image (CV_8UC3 for Bgr8/Rgb8, CV_8UC4 for Bgra8/Rgba8; any row
  // stride, no copy). Fills out.blobs, image_width and image_height; leaves stamp and frame alone.
  // Blobs whose centroid lies in no view region are dropped. Throws std::invalid_argument on an
  // empty image or a type that does not match the format. Not thread-safe (reuses scratch buffers).
  void extract(const cv::Mat& image, PixelFormat format, BlobFrame& out);

  // How the pixels are tested and classified: SIMD (the default; the best instruction set of the
  // machine, chosen at run time) or the scalar reference. Both give the same blobs, bit for bit.
  enum class PixelPass { Simd, Scalar };
  void setPixelPass(PixelPass pass) { pixel_pass_ = pass; }
  PixelPass pixelPass() const { return pixel_pass_; }
  // The instruction set the SIMD pass runs on here (Highway's name: "SSE4", "AVX2", "AVX3" for
  // AVX-512, ...).
  static const char* pixelPassTarget();

  // Statistics of the last extract() call.
  struct Stats {
    std::size_t bright_pixels = 0;  // pixels classified
    std::size_t components = 0;     // PCCL components before joining and merging
    std::size_t joined = 0;         // components joined to a touching one of the same class
    std::size_t merged = 0;         // components absorbed by merging
    std::size_t dropped_small = 0;  // merged components under min_area
    std::size_t outside_views = 0;  // blobs in no view region
    std::size_t split = 0;          // blobs split in two or more (overlapping same-class markers)
  };
  const Stats& lastStats() const { return stats_; }

  // Running sums of one component (integers: exact merging, no rounding drift).
  struct Component {
    std::int64_t sum_w = 0, sum_wx = 0, sum_wy = 0;      // weights: brightness above threshold + 1
    std::int64_t sum_wxx = 0, sum_wyy = 0, sum_wxy = 0;  // second moments (shape)
    std::int64_t sum_i = 0;                              // brightness 0..255
    // The odd rows' share (the second field of interlaced video): a comb of two fields shifted
    // by motion is elongated like two markers, but its fields' centroids differ by the shift.
    std::int64_t sum_w_odd = 0, sum_wx_odd = 0, sum_wy_odd = 0;
    std::int32_t area = 0;
    std::uint8_t colour_class = 0;
  };

 private:
  // A component while merging: its sums, centroid and view.
  struct Merged {
    Component sums;
    double x = 0.0, y = 0.0;
    int view = -1;
    bool changed = false;  // absorbed an entry in the last merge pass: only these can have new neighbours
  };
  struct MergeKey {
    double y, x;
    int bucket;  // class and view, then band of columns
    int row;     // pixel row of y
    int index;   // into merged_
  };

  int thresholdLevel() const;  // brightness_threshold as a grey level 1..255
  // PCCL over the rows of `pixels` (ScalarRowPixels in extraction.cpp: the scalar reference).
  template <class RowPixels>
  void label(const cv::Mat& image, RowPixels&& pixels);
  // The same from the SIMD pass's bright pixels (extraction_pixels.h), a block of rows at a time.
  void labelBlocks(const cv::Mat& image, PixelFormat format);
  static constexpr int kBlockRows = 16;
  void noteTouching(std::int32_t component, std::int32_t other);
  void joinTouching();
  void measure(Merged& m) const;
  std::size_t mergePass(double distance, bool first);
  void mergeAndMeasure(const cv::Mat& image, PixelFormat format, BlobFrame& out);
  struct BlobPixel {
    float x, y, w;  // position, weight
  };
  // A second look at the few blobs that may hold more than one marker (split_slot_ >= 0): their
  // pixels within a window of their second moments, from their own runs.
  struct PixelWindow {
    int x0, x1, y0, y1;  // inclusive
  };
  PixelWindow splitWindow(const Merged& m) const;
  // Each such blob's runs within its window, into split_runs_ (blob k's from split_run_begin_[k]).
  void collectSplitRuns();
  // Blob `slot`'s pixels into blob_pixels_.
  void gatherPixels(const cv::Mat& image, PixelFormat format, std::int32_t slot);
  // Peaks of blob_pixels_' weights along the major axis: the markers of a row (>= 3), or fewer
  // than 3 when the profile shows no row. Fills `centres` (pixels) and `areas`.
  int splitRow(const Merged& m, double angle, std::vector<double>* centres, std::vector<float>* areas);
  // The centres (x, y, x, y pixels) of the two touching markers of blob_pixels_ along `angle`, from
  // the pixels' moments (see extraction.cpp); false when the pixels show no pair.
  bool splitPair(const Merged& m, double angle, double centres[4]) const;

  std::vector<ColourClass> classes_;
  ColourLookup lookup_;
  RigConfig rig_;
  ExtractionParams params_;
  Stats stats_;
  PixelPass pixel_pass_ = PixelPass::Simd;
  // The SIMD pass's bright pixels of a block of rows: columns and offsets, brightest channels and
  // classes, each row's end, run starts and prefix sums.
  std::vector<std::int32_t> block_columns_, block_row_end_;
  std::vector<std::uint8_t> block_bytes_;
  std::vector<std::uint64_t> block_run_starts_;
  std::vector<std::uint32_t> block_sums_;

  std::vector<Component> components_;
  std::vector<std::pair<std::int32_t, std::int32_t>> touching_;  // component pairs that touch
  std::vector<std::int32_t> row_a_, row_b_;                      // PCCL labels of the previous and current row
  std::vector<std::int32_t> written_a_, written_b_;              // column ranges set in each, to clear only those
  struct Run {
    std::int32_t begin, end;  // columns [begin, end)
    std::int32_t label;       // id * 256 + class, as in the row buffers
  };
  std::vector<Run> runs_;               // every run of the frame, row by row
  std::vector<std::int32_t> row_runs_;  // row y's runs start at row_runs_[y]; one more for the end
  // Which blob a run's pixels ended in: PCCL label id -> joined component -> merged entry.
  std::vector<std::int32_t> joined_of_label_, merged_of_joined_;
  // Merging scratch, kept between frames.
  std::vector<Merged> merged_;
  std::vector<MergeKey> keys_, keys_by_row_, moved_keys_;
  std::vector<std::int32_t> parent_, index_, counts_, bucket_begin_;
  std::vector<std::int32_t> absorbed_;    // entries absorbed in this pass
  std::vector<std::int32_t> changed_;     // entries that absorbed in the last pass
  std::vector<std::int32_t> moved_list_;  // entries that have absorbed (moved) in any pass
  std::vector<std::uint8_t> dead_, moved_;
  int merge_bands_ = 1;  // column bands of this frame's merge buckets
  std::vector<BlobPixel> blob_pixels_;
  std::vector<float> along_;           // each blob pixel's coordinate along the axis
  std::vector<int> cluster_of_pixel_;  // each blob pixel's centre in a row's k-means
  std::vector<double> raw_profile_, profile_;
  std::vector<double> row_centres_;
  std::vector<float> row_areas_;
  // The blobs looked at again: slot per merged entry and per PCCL label (-1: none), windows and
  // runs per slot.
  struct SplitRun {
    std::int32_t slot, run, y;
  };
  std::vector<std::int32_t> split_slot_, split_slot_of_label_;
  std::vector<PixelWindow> split_windows_;
  std::vector<SplitRun> split_runs_, unsorted_runs_;
  std::vector<std::int32_t> split_run_begin_, split_fill_;
  std::vector<std::uint8_t> row_covered_;
  int image_width_ = 0, image_height_ = 0;
};

// Draws each blob over a BGR image in its class's colour (mean sample, scaled to full brightness)
// with a letter for its view (F, L, R).
void drawBlobs(cv::Mat& bgr, const BlobFrame& blobs, const std::vector<ColourClass>& classes);

}  // namespace core
}  // namespace mirror_mocap
