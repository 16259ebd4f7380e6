// The per-pixel pass of marker extraction in SIMD (Highway), one image row at a time: each pixel's
// brightest colour channel, the brightness test and the pixel's colour class, for the run
// building of MarkerExtractor (extraction.cpp). Compiled for every x86 instruction set Highway
// knows (SSSE3, SSE4, AVX2, AVX-512, and a portable fallback) and dispatched at run time to the
// best the machine has, so that one binary runs on all of them.
#pragma once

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

// Row of `width` pixels of `channels` (3 or 4) bytes, red at byte `red` (0 or 2) of a pixel, green
// at 1, blue at 2 - red. Finds the row's bright pixels (brightest colour channel >= threshold) and
// returns how many, n; columns[0..n) are their columns in increasing order, intensity[0..n) their
// brightest channels and classes[0..n) their colour classes (ColourLookup::classify).
int classifyPixelRow(const std::uint8_t* row, int width, int channels, int red, int threshold, const PixelRowTables& tables,
                     std::int32_t* columns, std::uint8_t* intensity, std::uint8_t* classes);

// Entries each output array of classifyPixelRow needs for a row of `width` pixels (the row's
// pixels, and room for whole vectors).
int pixelRowBufferSize(int width);

// The instruction set classifyPixelRow runs on here (e.g. "AVX2", "AVX3" for AVX-512).
const char* pixelPassTarget();
// The instruction sets it is compiled for that this machine runs, best first.
std::vector<std::string> pixelPassTargets();
// Runs classifyPixelRow on that one from now on (a name of pixelPassTargets(); empty: the best
// again); false for another name. For tests; not thread-safe.
bool usePixelPassTarget(const std::string& name);

}  // namespace core
}  // namespace mirror_mocap
