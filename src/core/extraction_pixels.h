// The per-pixel pass of marker extraction in SIMD (Highway), a block of image rows at a time: the
// bright pixels of each row (brightest colour channel >= threshold) found from a bit mask of a
// vector of pixels, then each bright pixel's brightest channel and colour class, for the run
// building of MarkerExtractor (extraction.cpp). Compiled for every x86 instruction set Highway
// knows (SSSE3, SSE4, AVX2, AVX-512, and a portable fallback) and dispatched at run time to the
// best the machine has, so that one binary runs on all of them.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace mirror_mocap {
namespace core {

struct PixelRowTables {
  const std::uint32_t* reciprocal;  // ColourLookup's fixed-point 1/(r+g+b), index r+g+b in 0..765
  const std::uint8_t* classes;      // its class table; readable 3 bytes past the last cell
  int shift;                        // of the reciprocal's fixed point
  int bins;                         // cells per chromaticity axis
};

// Where the bright pixels of a block of rows go; each array has pixelBlockBufferSize entries.
struct BrightPixels {
  std::int32_t* columns;  // in row order, then increasing column
  // Scratch: each pixel's colour bytes in the image's order (red first or blue first), or, on
  // instruction sets without a native compress, its byte offset from the block's first row.
  std::uint8_t *channel0, *channel1, *channel2;
  std::int32_t* offsets;
  std::uint8_t* intensity;  // brightest colour channel
  std::uint8_t* classes;    // ColourLookup::classify
  std::int32_t* row_end;    // per row of the block: the count of bright pixels up to its end
  // The runs (consecutive columns of one class in a row): bit i set where pixel i starts one, and
  // bit `count` (the end); pixelBlockBufferSize / 64 + 2 words.
  std::uint64_t* run_starts;
  // Exclusive prefix sums, modulo 2^32, of each pixel's weight w = intensity - threshold + 1, w x
  // and w x^2 (x its column): a run's sums from two entries each (count + 1 entries). Filled only
  // when pixelPassPrefixSums() (AVX-512: below it, they cost more than summing each run).
  std::uint32_t *sum_w, *sum_wx, *sum_wxx;
};

// The `rows` rows of `width` pixels of `channels` (3 or 4) bytes from `block` on, rows `step`
// bytes apart (step * rows < 2^31), red at byte `red` (0 or 2) of a pixel, green at 1, blue at
// 2 - red. Fills `out` and returns the number of bright pixels. Entry -1 of `columns` and
// `classes` is read (any value). The first `prefetch_rows` rows after the block (those of the next
// call) are prefetched into the caches as the block is read.
int brightPixelsOfBlock(const std::uint8_t* block, std::size_t step, int rows, int width, int channels, int red, int threshold,
                        int prefetch_rows, const PixelRowTables& tables, const BrightPixels& out);

// Entries each array of BrightPixels needs for `rows` rows of `width` pixels (every pixel, and
// room for whole vectors); row_end needs `rows`.
std::size_t pixelBlockBufferSize(int width, int rows);

// Whether brightPixelsOfBlock fills BrightPixels::sum_w, sum_wx and sum_wxx (on the instruction
// set it runs on now).
bool pixelPassPrefixSums();
// The instruction set brightPixelsOfBlock runs on here (e.g. "AVX2", "AVX3" for AVX-512).
const char* pixelPassTarget();
// The instruction sets it is compiled for that this machine runs, best first.
std::vector<std::string> pixelPassTargets();
// Runs brightPixelsOfBlock on that one from now on (a name of pixelPassTargets(); empty: the best
// again); false for another name. For tests; not thread-safe.
bool usePixelPassTarget(const std::string& name);

}  // namespace core
}  // namespace mirror_mocap
