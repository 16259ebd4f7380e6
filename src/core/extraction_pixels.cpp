// The per-pixel pass of extraction in SIMD (see extraction_pixels.h). Highway compiles this file
// once per instruction set (foreach_target re-includes it); classifyPixelRow calls the best one
// the machine supports.
#include "src/core/extraction_pixels.h"

#include <algorithm>
#include <string>
#include <vector>

#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "src/core/extraction_pixels.cpp"
#include <hwy/foreach_target.h>  // must come before highway.h
#include <hwy/highway.h>

HWY_BEFORE_NAMESPACE();
namespace mirror_mocap {
namespace core {
namespace HWY_NAMESPACE {
namespace hn = hwy::HWY_NAMESPACE;

// The same integer arithmetic as ColourLookup::classify (the scalar reference).
inline std::uint8_t classifyOne(unsigned r, unsigned g, unsigned b, const PixelRowTables& t) {
  const std::uint32_t inv = t.reciprocal[r + g + b];
  return t.classes[((r * inv) >> t.shift) * (t.bins + 1) + ((g * inv) >> t.shift)];
}

template <int kChannels, int kRed>
int ClassifyRowT(const std::uint8_t* HWY_RESTRICT row, int width, int threshold, const PixelRowTables& t,
                 std::int32_t* HWY_RESTRICT columns, std::uint8_t* HWY_RESTRICT intensity, std::uint8_t* HWY_RESTRICT classes) {
  const hn::ScalableTag<std::uint8_t> d8;
  const hn::ScalableTag<std::uint32_t> d32;
  const hn::RebindToSigned<decltype(d32)> di32;
  const hn::Rebind<std::uint8_t, decltype(d32)> d8q;  // as many bytes as d32 has lanes
  const int n = static_cast<int>(hn::Lanes(d8));
  const int n32 = static_cast<int>(hn::Lanes(d32));
  int count = 0;
  int x = 0;
  // 1. The bright columns, a vector of pixels at a time while the mask fits a 64-bit word.
  const auto thr = hn::Set(d8, static_cast<std::uint8_t>(threshold));
  const auto colour_bytes = hn::BitCast(d8, hn::Set(d32, kChannels == 4 ? 0x00FFFFFFu : 0xFFFFFFFFu));
  for (; n % 8 == 0 && n <= 64 && x + n <= width; x += n) {
    const std::uint8_t* p = row + x * kChannels;
    // Dark stretches first, on the raw bytes: no colour byte of these pixels reaches the threshold.
    auto brightest = hn::And(hn::Max(hn::LoadU(d8, p), hn::Max(hn::LoadU(d8, p + n), hn::LoadU(d8, p + 2 * n))), colour_bytes);
    if (kChannels == 4) brightest = hn::Max(brightest, hn::And(hn::LoadU(d8, p + 3 * n), colour_bytes));
    if (hn::AllFalse(d8, hn::Eq(hn::Max(brightest, thr), brightest))) continue;
    hn::Vec<decltype(d8)> c0, c1, c2, c3;
    if (kChannels == 4) {
      hn::LoadInterleaved4(d8, p, c0, c1, c2, c3);
    } else {
      hn::LoadInterleaved3(d8, p, c0, c1, c2);
    }
    const auto max_channel = hn::Max(c0, hn::Max(c1, c2));
    std::uint64_t bits = 0;
    hn::StoreMaskBits(d8, hn::Eq(hn::Max(max_channel, thr), max_channel), reinterpret_cast<std::uint8_t*>(&bits));
    for (; bits != 0; bits &= bits - 1) columns[count++] = x + __builtin_ctzll(bits);
  }
  for (; x < width; ++x) {
    const std::uint8_t* p = row + x * kChannels;
    if (std::max(p[0], std::max(p[1], p[2])) >= threshold) columns[count++] = x;
  }
  if (count == 0) return 0;
  // 2. Their channels, brightest channel and class, a vector of 32-bit lanes at a time: each
  // pixel's bytes gathered as one word (3 channels: the word ending with the pixel, so that it
  // stays inside the row; column 0 has no byte before it and is done on its own).
  int i = 0;
  if (kChannels == 3 && columns[0] == 0) {
    const unsigned r = row[kRed], g = row[1], b = row[2 - kRed];
    intensity[0] = static_cast<std::uint8_t>(std::max(r, std::max(g, b)));
    classes[0] = classifyOne(r, g, b, t);
    i = 1;
  }
  for (int k = count; k < count + n32; ++k) columns[k] = columns[count - 1];  // whole vectors
  constexpr int kFirstByte = kChannels == 3 ? 8 : 0;                          // bit of the pixel's first channel in the word
  const auto low_byte = hn::Set(d32, 0xFFu);
  const auto cell_row = hn::Set(d32, static_cast<std::uint32_t>(t.bins + 1));
  const auto* words = reinterpret_cast<const std::uint32_t*>(row);
  for (; i < count; i += n32) {
    const auto column = hn::LoadU(di32, columns + i);
    const auto offset = kChannels == 3 ? hn::Sub(hn::Mul(column, hn::Set(di32, 3)), hn::Set(di32, 1)) : hn::ShiftLeft<2>(column);
    const auto word = hn::GatherOffset(d32, words, offset);
    const auto ch0 = hn::And(hn::ShiftRight<kFirstByte>(word), low_byte);
    const auto g = hn::And(hn::ShiftRight<kFirstByte + 8>(word), low_byte);
    const auto ch2 = hn::And(hn::ShiftRight<kFirstByte + 16>(word), low_byte);
    const auto r = kRed == 0 ? ch0 : ch2, b = kRed == 0 ? ch2 : ch0;
    const auto inv = hn::GatherIndex(d32, t.reciprocal, hn::BitCast(di32, hn::Add(r, hn::Add(g, b))));
    const auto u = hn::ShiftRightSame(hn::Mul(r, inv), t.shift);
    const auto v = hn::ShiftRightSame(hn::Mul(g, inv), t.shift);
    const auto cell = hn::BitCast(di32, hn::Add(hn::Mul(u, cell_row), v));
    const auto cls = hn::And(hn::GatherOffset(d32, reinterpret_cast<const std::uint32_t*>(t.classes), cell), low_byte);
    hn::StoreU(hn::DemoteTo(d8q, hn::BitCast(di32, hn::Max(r, hn::Max(g, b)))), d8q, intensity + i);
    hn::StoreU(hn::DemoteTo(d8q, hn::BitCast(di32, cls)), d8q, classes + i);
  }
  return count;
}

int ClassifyRow(const std::uint8_t* row, int width, int channels, int red, int threshold, const PixelRowTables& t,
                std::int32_t* columns, std::uint8_t* intensity, std::uint8_t* classes) {
  if (channels == 4) {
    return red == 0 ? ClassifyRowT<4, 0>(row, width, threshold, t, columns, intensity, classes)
                    : ClassifyRowT<4, 2>(row, width, threshold, t, columns, intensity, classes);
  }
  return red == 0 ? ClassifyRowT<3, 0>(row, width, threshold, t, columns, intensity, classes)
                  : ClassifyRowT<3, 2>(row, width, threshold, t, columns, intensity, classes);
}

}  // namespace HWY_NAMESPACE
}  // namespace core
}  // namespace mirror_mocap
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
namespace mirror_mocap {
namespace core {

namespace {

using ClassifyRowFn = int (*)(const std::uint8_t*, int, int, int, int, const PixelRowTables&, std::int32_t*, std::uint8_t*,
                              std::uint8_t*);

// The instruction sets compiled, best first, with what the CPU (and the system, for the wider
// registers' state) must support for each (Highway's requirements of the target). The choice is
// made here rather than by HWY_DYNAMIC_DISPATCH, which lives in libhwy: that library's start-up
// code runs RDTSCP, which valgrind cannot run on a CPU without it (scripts/count_instructions).
struct PixelTarget {
  const char* name;
  bool (*supported)();
  ClassifyRowFn classify;
};
const PixelTarget kTargets[] = {
    {"AVX3",
     [] {
       return __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512vl") && __builtin_cpu_supports("avx512dq") &&
              __builtin_cpu_supports("avx512bw");
     },
     HWY_CHOOSE_AVX3(ClassifyRow)},
    {"AVX2",
     [] {
       return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("bmi") && __builtin_cpu_supports("bmi2") &&
              __builtin_cpu_supports("fma");
     },
     HWY_CHOOSE_AVX2(ClassifyRow)},
    {"SSE4", [] { return __builtin_cpu_supports("sse4.2") && __builtin_cpu_supports("pclmul") && __builtin_cpu_supports("aes"); },
     HWY_CHOOSE_SSE4(ClassifyRow)},
    {"SSSE3", [] { return __builtin_cpu_supports("ssse3") != 0; }, HWY_CHOOSE_SSSE3(ClassifyRow)},
    {"EMU128", [] { return true; }, HWY_CHOOSE_FALLBACK(ClassifyRow)},
};

const PixelTarget* bestTarget() {
  for (const PixelTarget& t : kTargets) {
    if (t.classify != nullptr && t.supported()) return &t;
  }
  return &kTargets[sizeof(kTargets) / sizeof(kTargets[0]) - 1];
}

const PixelTarget*& chosenTarget() {
  static const PixelTarget* chosen = bestTarget();
  return chosen;
}

}  // namespace

int classifyPixelRow(const std::uint8_t* row, int width, int channels, int red, int threshold, const PixelRowTables& tables,
                     std::int32_t* columns, std::uint8_t* intensity, std::uint8_t* classes) {
  return chosenTarget()->classify(row, width, channels, red, threshold, tables, columns, intensity, classes);
}

// The row's pixels, and whole vectors of the widest instruction set (AVX-512: 16 lanes of 32 bits)
// past the last.
int pixelRowBufferSize(int width) { return width + 64; }

const char* pixelPassTarget() { return chosenTarget()->name; }

std::vector<std::string> pixelPassTargets() {
  std::vector<std::string> names;
  for (const PixelTarget& t : kTargets) {
    if (t.classify != nullptr && t.supported()) names.push_back(t.name);
  }
  return names;
}

bool usePixelPassTarget(const std::string& name) {
  if (name.empty()) {
    chosenTarget() = bestTarget();
    return true;
  }
  for (const PixelTarget& t : kTargets) {
    if (name == t.name && t.classify != nullptr && t.supported()) {
      chosenTarget() = &t;
      return true;
    }
  }
  return false;
}

}  // namespace core
}  // namespace mirror_mocap
#endif  // HWY_ONCE
