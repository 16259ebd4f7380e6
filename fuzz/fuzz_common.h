// Shared by the fuzz targets: the input layout of fuzz_extraction (so that make_fuzz_seeds writes
// seeds it reads) and a temp file for the readers that take a path.
#pragma once

#include <cstddef>
#include <cstdint>

namespace mirror_mocap {
namespace fuzz {

// fuzz_extraction input: this header, then pixel bytes (row by row, `row_padding` bytes after
// each row; missing bytes are zero).
struct ExtractionInputHeader {
  std::uint8_t format;         // PixelFormat index, mod 4
  std::uint8_t width_minus_1;  // width = 1 + width_minus_1 + 256 * (wide & 1)
  std::uint8_t height_minus_1;
  std::uint8_t wide;
  std::uint8_t row_padding;     // extra bytes per row (a step larger than width * channels), mod 16
  std::uint8_t threshold;       // brightness threshold = (1 + threshold) / 256
  std::uint8_t min_area;        // 1 + min_area % 32
  std::uint8_t merge_distance;  // merge_distance / 16 pixels
};
constexpr std::size_t kExtractionHeaderSize = sizeof(ExtractionInputHeader);

}  // namespace fuzz
}  // namespace mirror_mocap
