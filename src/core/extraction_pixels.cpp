// The per-pixel pass of extraction in SIMD (see extraction_pixels.h). Highway compiles this file
// once per instruction set (foreach_target re-includes it); brightPixelsOfBlock calls the best one
// the machine supports.
#include "src/core/extraction_pixels.h"

#include <cpuid.h>

#include <algorithm>
#include <cstring>
#include <string>
#include <vector>

// Also AVX-512 with VBMI2 (Highway's AVX3_DL, not compiled by default): its byte compress.
#ifndef HWY_WANT_AVX3_DL
#define HWY_WANT_AVX3_DL
#endif
#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "src/core/extraction_pixels.cpp"
#include <hwy/foreach_target.h>  // must come before highway.h
#include <hwy/highway.h>

HWY_BEFORE_NAMESPACE();
namespace mirror_mocap {
namespace core {
namespace HWY_NAMESPACE {
namespace hn = hwy::HWY_NAMESPACE;

// The test that opens both kernels, on one vector of pixels at p: false for a dark vector (no
// colour byte of its pixels reaches the threshold, found on the raw bytes first); otherwise the
// pixels' colour bytes de-interleaved into c0, c1, c2 (the image's channel order) and which pixels
// are bright (brightest colour channel >= threshold). `colour_bytes` masks out the alpha bytes.
template <int kChannels, class D>
HWY_INLINE bool BrightVector(D d8, const std::uint8_t* HWY_RESTRICT p, hn::Vec<D> thr, hn::Vec<D> colour_bytes, hn::Vec<D>& c0,
                             hn::Vec<D>& c1, hn::Vec<D>& c2, hn::Mask<D>& bright) {
  const std::size_t n = hn::Lanes(d8);
  auto brightest = hn::Max(hn::LoadU(d8, p), hn::Max(hn::LoadU(d8, p + n), hn::LoadU(d8, p + 2 * n)));
  if (kChannels == 4) brightest = hn::And(hn::Max(brightest, hn::LoadU(d8, p + 3 * n)), colour_bytes);
  if (hn::AllFalse(d8, hn::Eq(hn::Max(brightest, thr), brightest))) return false;
  if (kChannels == 4) {
    hn::Vec<D> c3;
    hn::LoadInterleaved4(d8, p, c0, c1, c2, c3);
  } else {
    hn::LoadInterleaved3(d8, p, c0, c1, c2);
  }
  const auto max_channel = hn::Max(c0, hn::Max(c1, c2));
  bright = hn::Eq(hn::Max(max_channel, thr), max_channel);
  return true;
}

// Prefetches the cache lines of `pixels` pixels from column x of the row at `ahead` (none when
// null) into L2: a row of the next block, fetched while this block's bright pixels are worked on,
// which reads no image; L2, not L1: a block's rows would push its lists out of L1.
template <int kChannels>
HWY_INLINE void PrefetchVector(const std::uint8_t* ahead, int x, int pixels) {
  if (ahead == nullptr) return;
  for (int k = 0; k < pixels * kChannels; k += 64) __builtin_prefetch(ahead + x * kChannels + k, 0, 2);
}

#if HWY_TARGET <= HWY_AVX3  // AVX-512: a native 32-bit compress

// Stores the lanes of v that m selects at p on (Lanes(d) may be written: the buffers have room).
// Into a register, then stored: compressing straight to memory is slow on some CPUs; 8-bit lanes
// without VBMI2 are compressed as 32-bit lanes by Highway, a quarter at a time, to memory.
template <class D, class V, class M, typename T>
HWY_INLINE void CompressTo(D d, V v, M m, T* HWY_RESTRICT p) {
#if HWY_TARGET != HWY_AVX3_DL
  if (sizeof(T) == 1) {
    hn::CompressStore(v, m, d, p);
    return;
  }
#endif
  hn::StoreU(hn::Compress(v, m), d, p);
}

// The bright pixels of one row, a vector of pixels at a time (at most 64: one mask word), the
// last pixels from a copy padded with dark ones: their columns, and their colour bytes in the
// image's channel order, compressed out of the de-interleaved channels.
template <int kChannels>
HWY_INLINE int BrightPixelsOfRow(const std::uint8_t* HWY_RESTRICT row, const std::uint8_t* ahead, int width, int threshold,
                                 std::int32_t* HWY_RESTRICT columns, std::uint8_t* HWY_RESTRICT ch0,
                                 std::uint8_t* HWY_RESTRICT ch1, std::uint8_t* HWY_RESTRICT ch2) {
  const hn::CappedTag<std::uint8_t, 64> d8;
  const hn::Repartition<std::uint32_t, decltype(d8)> d32;
  constexpr int kMaxLanes = 64;
  const int n = static_cast<int>(hn::Lanes(d8));
  const int n32 = static_cast<int>(hn::Lanes(d32));
  const auto thr = hn::Set(d8, static_cast<std::uint8_t>(threshold));
  const auto colour_bytes = hn::BitCast(d8, hn::Set(d32, 0x00FFFFFFu));  // 4 channels: not alpha
  // Made once: Highway builds an Iota lane by lane in memory.
#if HWY_TARGET == HWY_AVX3_DL
  const hn::Rebind<std::uint8_t, decltype(d32)> d8q;  // a quarter of d8
  const auto byte_lane = hn::Iota(d8, 0);
#else
  const auto lane = hn::Iota(d32, 0);
#endif
  auto* HWY_RESTRICT column_out = reinterpret_cast<std::uint32_t*>(columns);
  int count = 0;
  auto pixels = [&](const std::uint8_t* HWY_RESTRICT p, int x) {
    hn::Vec<decltype(d8)> c0, c1, c2;
    hn::Mask<decltype(d8)> bright;
    if (!BrightVector<kChannels>(d8, p, thr, colour_bytes, c0, c1, c2, bright)) return;
    CompressTo(d8, c0, bright, ch0 + count);
    CompressTo(d8, c1, bright, ch1 + count);
    CompressTo(d8, c2, bright, ch2 + count);
#if HWY_TARGET == HWY_AVX3_DL
    // The columns: the bright lanes' numbers compressed as bytes, widened to 32 bits a quarter at
    // a time; all four quarters stored (past the bright ones, stale entries in the buffer).
    alignas(64) std::uint8_t bright_lanes[kMaxLanes];
    hn::Store(hn::Compress(byte_lane, bright), d8, bright_lanes);
    const auto first_column = hn::Set(d32, static_cast<std::uint32_t>(x));
    for (int k = 0; k < 4; ++k) {
      hn::StoreU(hn::Add(hn::PromoteTo(d32, hn::Load(d8q, bright_lanes + k * n32)), first_column), d32,
                 column_out + count + k * n32);
    }
    count += static_cast<int>(hn::CountTrue(d8, bright));
#else
    std::uint64_t bits = 0;
    hn::StoreMaskBits(d8, bright, reinterpret_cast<std::uint8_t*>(&bits));
    // The columns a quarter of the vector at a time (32-bit lanes).
    for (int k = 0; k < 4; ++k) {
      const std::uint64_t quarter = bits >> (k * n32);
      const auto m = hn::LoadMaskBits(d32, reinterpret_cast<const std::uint8_t*>(&quarter));
      hn::StoreU(hn::Compress(hn::Add(lane, hn::Set(d32, static_cast<std::uint32_t>(x + k * n32))), m), d32, column_out + count);
      count += static_cast<int>(hn::CountTrue(d32, m));
    }
#endif
  };
  int x = 0;
  for (; x + n <= width; x += n) {
    PrefetchVector<kChannels>(ahead, x, n);
    pixels(row + x * kChannels, x);
  }
  if (x < width) {
    PrefetchVector<kChannels>(ahead, x, width - x);
    // Masked loads: no byte past the row is read (AVX-512 suppresses their faults), and the lanes
    // past it are zero: dark (threshold >= 1). A call to memcpy would spill the loop's constants.
    alignas(64) std::uint8_t tail[kMaxLanes * kChannels];
    const int bytes = (width - x) * kChannels;
    for (int k = 0; k < kChannels; ++k) {
      const auto in_row = hn::FirstN(d8, static_cast<std::size_t>(std::max(0, bytes - k * n)));
      hn::Store(hn::MaskedLoad(in_row, d8, row + x * kChannels + k * n), d8, tail + k * n);
    }
    pixels(tail, x);
  }
  return count;
}

// `previous`'s last lane in lane 0, then v's lanes moved up by one (valignd).
template <class V>
HWY_INLINE V ShiftUpOneLane(V v, V previous) {
  return V{_mm512_alignr_epi32(v.raw, previous.raw, 15)};
}
// v's lanes moved up by `k` (1..15), zeros shifted in.
template <int k, class V>
HWY_INLINE V ShiftUpLanesZero(V v) {
  return V{_mm512_alignr_epi32(v.raw, _mm512_setzero_si512(), 16 - k)};
}
// Each lane the sum of v's lanes up to it (4 shifts and adds for 16 lanes).
template <class V>
HWY_INLINE V InclusiveSums(V v) {
  v = hn::Add(v, ShiftUpLanesZero<1>(v));
  v = hn::Add(v, ShiftUpLanesZero<2>(v));
  v = hn::Add(v, ShiftUpLanesZero<4>(v));
  return hn::Add(v, ShiftUpLanesZero<8>(v));
}

// One loop over the block's bright pixels, a vector of 16 pixels (32-bit lanes) at a time: each
// pixel's brightest channel and class, with the same integer arithmetic as ColourLookup::classify
// (the reciprocal and the class gathered from the tables); the bits of the pixels that start a run
// (their column does not follow the previous pixel's, or their class differs: the class before
// lane 0 carried over from the vector before); and the prefix sums, modulo 2^32, of each pixel's
// weight w, w x and w x^2 (in-vector sums by lane shifts, then the sums of the vectors before).
// Whole vectors are read and written: past `count` the bytes are stale but in the buffers, and
// any bytes index inside the tables; entry -1 of the lists is read for pixel 0.
template <int kRed>
HWY_INLINE void ClassifyAndSumPixels(const BrightPixels& px, int count, int threshold, const PixelRowTables& t) {
  const hn::ScalableTag<std::uint32_t> d32;
  static_assert(hn::MaxLanes(d32) == 16, "AVX-512: 16 lanes of 32 bits");
  const hn::RebindToSigned<decltype(d32)> di32;
  const hn::Rebind<std::uint8_t, decltype(d32)> d8q;  // as many bytes as d32 has lanes
  constexpr int n32 = 16;
  const auto low_byte = hn::Set(d32, 0xFFu);
  const auto one = hn::Set(d32, 1u);
  const auto cell_row = hn::Set(d32, static_cast<std::uint32_t>(t.bins + 1));
  const auto w_offset = hn::Set(d32, static_cast<std::uint32_t>(threshold) - 1u);
  const auto last_lane = hn::IndicesFromVec(d32, hn::Set(di32, n32 - 1));
  auto* HWY_RESTRICT start_bytes = reinterpret_cast<std::uint8_t*>(px.run_starts);
  auto cls_before_lanes = hn::Set(d32, px.classes[-1]);                // its last lane: the class before pixel 0
  auto sw = hn::Zero(d32), swx = hn::Zero(d32), swxx = hn::Zero(d32);  // all lanes: the sums before
  for (int i = 0; i < count; i += n32) {
    const auto ch0 = hn::PromoteTo(d32, hn::LoadU(d8q, px.channel0 + i));
    const auto g = hn::PromoteTo(d32, hn::LoadU(d8q, px.channel1 + i));
    const auto ch2 = hn::PromoteTo(d32, hn::LoadU(d8q, px.channel2 + i));
    const auto r = kRed == 0 ? ch0 : ch2, b = kRed == 0 ? ch2 : ch0;
    const auto inv = hn::GatherIndex(d32, t.reciprocal, hn::BitCast(di32, hn::Add(r, hn::Add(g, b))));
    const auto u = hn::ShiftRightSame(hn::Mul(r, inv), t.shift);
    const auto v = hn::ShiftRightSame(hn::Mul(g, inv), t.shift);
    const auto cell = hn::BitCast(di32, hn::Add(hn::Mul(u, cell_row), v));
    const auto cls = hn::And(hn::GatherOffset(d32, reinterpret_cast<const std::uint32_t*>(t.classes), cell), low_byte);
    const auto intensity = hn::Max(r, hn::Max(g, b));
    hn::StoreU(hn::DemoteTo(d8q, hn::BitCast(di32, intensity)), d8q, px.intensity + i);
    hn::StoreU(hn::DemoteTo(d8q, hn::BitCast(di32, cls)), d8q, px.classes + i);
    const auto x = hn::BitCast(d32, hn::LoadU(di32, px.columns + i));
    const auto x_before = hn::BitCast(d32, hn::LoadU(di32, px.columns + i - 1));
    const auto starts = hn::Or(hn::Ne(x, hn::Add(x_before, one)), hn::Ne(cls, ShiftUpOneLane(cls, cls_before_lanes)));
    hn::StoreMaskBits(d32, starts, start_bytes + i / 8);  // 16 bits: i / 8 is a whole byte
    cls_before_lanes = cls;
    const auto w = hn::Sub(intensity, w_offset);
    const auto wx = hn::Mul(w, x), wxx = hn::Mul(wx, x);
    const auto sw_to = hn::Add(sw, InclusiveSums(w)), swx_to = hn::Add(swx, InclusiveSums(wx)),
               swxx_to = hn::Add(swxx, InclusiveSums(wxx));
    hn::StoreU(hn::Sub(sw_to, w), d32, px.sum_w + i);
    hn::StoreU(hn::Sub(swx_to, wx), d32, px.sum_wx + i);
    hn::StoreU(hn::Sub(swxx_to, wxx), d32, px.sum_wxx + i);
    sw = hn::TableLookupLanes(sw_to, last_lane);
    swx = hn::TableLookupLanes(swx_to, last_lane);
    swxx = hn::TableLookupLanes(swxx_to, last_lane);
  }
  // Entry `count`: the whole vectors' sums counted pixels past it (stale bytes); sum up to it.
  if (count > 0) {
    const int i = count - 1;
    const std::uint32_t x = static_cast<std::uint32_t>(px.columns[i]),
                        w = px.intensity[i] - (static_cast<std::uint32_t>(threshold) - 1u);
    px.sum_w[count] = px.sum_w[i] + w;
    px.sum_wx[count] = px.sum_wx[i] + w * x;
    px.sum_wxx[count] = px.sum_wxx[i] + w * x * x;
  } else {
    px.sum_w[0] = px.sum_wx[0] = px.sum_wxx[0] = 0;
  }
}

#else  // no native compress (Highway's would cost more than it saves): bit scans and gathers

// The same integer arithmetic as ColourLookup::classify (the scalar reference).
inline std::uint8_t classifyOne(unsigned r, unsigned g, unsigned b, const PixelRowTables& t) {
  const std::uint32_t inv = t.reciprocal[r + g + b];
  return t.classes[((r * inv) >> t.shift) * (t.bins + 1) + ((g * inv) >> t.shift)];
}

// The bright columns of one row, a vector of pixels at a time (at most 64: one mask word), the
// last pixels from a copy padded with dark ones. Each column's byte offset (from the block's first
// row, `row_offset` for this row) goes beside it for the gathers of ClassifyPixels.
template <int kChannels>
HWY_INLINE int BrightColumnsOfRow(const std::uint8_t* HWY_RESTRICT row, const std::uint8_t* ahead, int width, int threshold,
                                  std::int32_t row_offset, std::int32_t* HWY_RESTRICT columns,
                                  std::int32_t* HWY_RESTRICT offsets) {
  const hn::CappedTag<std::uint8_t, 64> d8;
  const hn::Repartition<std::uint32_t, decltype(d8)> d32;
  constexpr int kMaxLanes = 64;
  const int n = static_cast<int>(hn::Lanes(d8));
  const auto thr = hn::Set(d8, static_cast<std::uint8_t>(threshold));
  const auto colour_bytes = hn::BitCast(d8, hn::Set(d32, 0x00FFFFFFu));  // 4 channels: not alpha
  // Bit k: pixel k of the vector at p is bright.
  auto brightBits = [&](const std::uint8_t* HWY_RESTRICT p) -> std::uint64_t {
    hn::Vec<decltype(d8)> c0, c1, c2;
    hn::Mask<decltype(d8)> bright;
    if (!BrightVector<kChannels>(d8, p, thr, colour_bytes, c0, c1, c2, bright)) return 0;
    std::uint64_t bits = 0;
    hn::StoreMaskBits(d8, bright, reinterpret_cast<std::uint8_t*>(&bits));
    return bits;
  };
  int count = 0;
  auto emit = [&](int x, std::uint64_t bits) {
    for (; bits != 0; bits &= bits - 1) {
      const int column = x + static_cast<int>(hwy::Num0BitsBelowLS1Bit_Nonzero64(bits));
      columns[count] = column;
      // 3 channels: the word ending with the pixel, so that it stays inside the row.
      offsets[count] = row_offset + column * kChannels - (kChannels == 3 ? 1 : 0);
      ++count;
    }
  };
  int x = 0;
  for (; x + n <= width; x += n) {
    PrefetchVector<kChannels>(ahead, x, n);
    emit(x, brightBits(row + x * kChannels));
  }
  if (x < width) {
    PrefetchVector<kChannels>(ahead, x, width - x);
    alignas(64) std::uint8_t tail[kMaxLanes * kChannels] = {};  // zero: dark (threshold >= 1)
    std::memcpy(tail, row + x * kChannels, static_cast<std::size_t>(width - x) * kChannels);
    emit(x, brightBits(tail));
  }
  return count;
}

// Each bright pixel's brightest channel and class, a vector of 32-bit lanes at a time: the
// pixel's bytes gathered as one word from its offset, the reciprocal and the class gathered from
// the tables. `offsets` holds whole vectors (the caller repeats the last). A negative offset (3
// channels: column 0 of the block's first row, which has no byte before it) can only be the first
// and is done on its own.
template <int kChannels, int kRed>
HWY_INLINE void ClassifyGatheredPixels(const std::uint8_t* HWY_RESTRICT block, const std::int32_t* HWY_RESTRICT offsets,
                                       int count, const PixelRowTables& t, std::uint8_t* HWY_RESTRICT intensity,
                                       std::uint8_t* HWY_RESTRICT classes) {
  const hn::ScalableTag<std::uint32_t> d32;
  const hn::RebindToSigned<decltype(d32)> di32;
  const hn::Rebind<std::uint8_t, decltype(d32)> d8q;  // as many bytes as d32 has lanes
  const int n32 = static_cast<int>(hn::Lanes(d32));
  int i = 0;
  if (kChannels == 3 && offsets[0] < 0) {
    const unsigned r = block[kRed], g = block[1], b = block[2 - kRed];
    intensity[0] = static_cast<std::uint8_t>(std::max(r, std::max(g, b)));
    classes[0] = classifyOne(r, g, b, t);
    i = 1;
  }
  constexpr int kFirstByte = kChannels == 3 ? 8 : 0;  // bit of the pixel's first channel in the word
  const auto low_byte = hn::Set(d32, 0xFFu);
  const auto cell_row = hn::Set(d32, static_cast<std::uint32_t>(t.bins + 1));
  const auto* words = reinterpret_cast<const std::uint32_t*>(block);
  for (; i < count; i += n32) {
    const auto word = hn::GatherOffset(d32, words, hn::LoadU(di32, offsets + i));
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
}

#endif

#if HWY_TARGET > HWY_AVX3
// The bits of the block's listed pixels that start a run: a pixel's column does not follow the
// previous pixel's, or its class differs. Whole vectors are read; entry -1 of the lists is read
// for pixel 0. (With AVX-512, ClassifyAndSumPixels sets them.)
HWY_INLINE void MarkRunStarts(const BrightPixels& px, int count) {
  const hn::ScalableTag<std::uint32_t> d32;
  const hn::RebindToSigned<decltype(d32)> di32;
  const hn::Rebind<std::uint8_t, decltype(d32)> d8q;
  const int n32 = static_cast<int>(hn::Lanes(d32));
  const auto one = hn::Set(d32, 1u);
  for (int word = 0; word * 64 < count; ++word) {
    std::uint64_t bits = 0;
    for (int j = 0; j < 64; j += n32) {  // 64 / n32 vectors: a fixed count
      const int i = word * 64 + j;
      const auto x = hn::BitCast(d32, hn::LoadU(di32, px.columns + i));
      const auto x_before = hn::BitCast(d32, hn::LoadU(di32, px.columns + i - 1));
      const auto cls = hn::PromoteTo(d32, hn::LoadU(d8q, px.classes + i));
      const auto cls_before = hn::PromoteTo(d32, hn::LoadU(d8q, px.classes + i - 1));
      const auto starts = hn::Or(hn::Ne(x, hn::Add(x_before, one)), hn::Ne(cls, cls_before));
      std::uint64_t lanes = 0;
      hn::StoreMaskBits(d32, starts, reinterpret_cast<std::uint8_t*>(&lanes));
      bits |= lanes << j;
    }
    px.run_starts[word] = bits;
  }
}
#endif

// The run starts completed: the bits past `count` cleared, bit `count` (the end) and each row's
// first pixel set.
HWY_INLINE void FinishRunStarts(const BrightPixels& px, int rows, int count) {
  const int last = count >> 6;
  px.run_starts[last] = (count & 63) == 0 ? 0 : px.run_starts[last] & ((std::uint64_t{1} << (count & 63)) - 1);
  px.run_starts[last] |= std::uint64_t{1} << (count & 63);
  for (int r = 0, begin = 0; r < rows; begin = px.row_end[r++]) {
    if (begin < px.row_end[r]) px.run_starts[begin >> 6] |= std::uint64_t{1} << (begin & 63);
  }
}

// All rows' bright pixels first, then their classes in one loop: the gathers of many rows
// overlap, where a row's few would wait on each other's latency.
template <int kChannels, int kRed>
int BrightPixelsOfBlockT(const std::uint8_t* block, std::size_t step, int rows, int width, int threshold, int prefetch_rows,
                         const PixelRowTables& t, const BrightPixels& out) {
  int count = 0;
  for (int r = 0; r < rows; ++r) {
    const std::size_t row_offset = static_cast<std::size_t>(r) * step;
    const std::uint8_t* ahead = r < prefetch_rows ? block + row_offset + static_cast<std::size_t>(rows) * step : nullptr;
#if HWY_TARGET <= HWY_AVX3
    count += BrightPixelsOfRow<kChannels>(block + row_offset, ahead, width, threshold, out.columns + count, out.channel0 + count,
                                          out.channel1 + count, out.channel2 + count);
#else
    count += BrightColumnsOfRow<kChannels>(block + row_offset, ahead, width, threshold, static_cast<std::int32_t>(row_offset),
                                           out.columns + count, out.offsets + count);
#endif
    out.row_end[r] = count;
  }
#if HWY_TARGET <= HWY_AVX3
  ClassifyAndSumPixels<kRed>(out, count, threshold, t);
#else
  if (count > 0) {
    const int n32 = static_cast<int>(hn::Lanes(hn::ScalableTag<std::uint32_t>()));
    for (int k = count; k < count + n32; ++k) out.offsets[k] = out.offsets[count - 1];  // whole vectors
    ClassifyGatheredPixels<kChannels, kRed>(block, out.offsets, count, t, out.intensity, out.classes);
  }
  MarkRunStarts(out, count);
#endif
  FinishRunStarts(out, rows, count);
  return count;
}

int BrightPixelsOfBlock(const std::uint8_t* block, std::size_t step, int rows, int width, int channels, int red, int threshold,
                        int prefetch_rows, const PixelRowTables& t, const BrightPixels& out) {
  if (channels == 4) {
    return red == 0 ? BrightPixelsOfBlockT<4, 0>(block, step, rows, width, threshold, prefetch_rows, t, out)
                    : BrightPixelsOfBlockT<4, 2>(block, step, rows, width, threshold, prefetch_rows, t, out);
  }
  return red == 0 ? BrightPixelsOfBlockT<3, 0>(block, step, rows, width, threshold, prefetch_rows, t, out)
                  : BrightPixelsOfBlockT<3, 2>(block, step, rows, width, threshold, prefetch_rows, t, out);
}

}  // namespace HWY_NAMESPACE
}  // namespace core
}  // namespace mirror_mocap
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
namespace mirror_mocap {
namespace core {

namespace {

// A feature bit of CPUID leaf 7 (registers EAX, EBX, ECX, EDX: 0..3), for the features that some
// compilers' __builtin_cpu_supports does not name (Clang 14: VAES, AVX-VNNI).
bool cpuidLeaf7Bit(unsigned subleaf, int reg, int bit) {
  unsigned r[4] = {0, 0, 0, 0};
  if (!__get_cpuid_count(7, subleaf, &r[0], &r[1], &r[2], &r[3])) return false;
  return ((r[reg] >> bit) & 1u) != 0;
}

using BlockFn = int (*)(const std::uint8_t*, std::size_t, int, int, int, int, int, int, const PixelRowTables&,
                        const BrightPixels&);

// The instruction sets compiled, best first, with what the CPU (and the system, for the wider
// registers' state) must support for each (Highway's requirements of the target). The choice is
// made here rather than by HWY_DYNAMIC_DISPATCH, which lives in libhwy: that library's start-up
// code runs RDTSCP, which valgrind cannot run on a CPU without it (scripts/count_instructions).
struct PixelTarget {
  const char* name;
  bool (*supported)();
  BlockFn classify;
  bool prefix_sums;  // BrightPixels::sum_w, ... filled
};
const PixelTarget kTargets[] = {
    {"AVX3_DL",
     [] {
       return __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512vl") && __builtin_cpu_supports("avx512dq") &&
              __builtin_cpu_supports("avx512bw") && __builtin_cpu_supports("avx512vbmi") &&
              __builtin_cpu_supports("avx512vbmi2") && __builtin_cpu_supports("avx512vnni") &&
              __builtin_cpu_supports("avx512bitalg") && __builtin_cpu_supports("avx512vpopcntdq") &&
              __builtin_cpu_supports("vpclmulqdq") && cpuidLeaf7Bit(0, 2, 9) /* VAES */ &&
              cpuidLeaf7Bit(1, 0, 4) /* AVX-VNNI, in Highway's AVX3_DL flags */;
     },
     HWY_CHOOSE_AVX3_DL(BrightPixelsOfBlock), true},
    {"AVX3",
     [] {
       return __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512vl") && __builtin_cpu_supports("avx512dq") &&
              __builtin_cpu_supports("avx512bw");
     },
     HWY_CHOOSE_AVX3(BrightPixelsOfBlock), true},
    {"AVX2",
     [] {
       return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("bmi") && __builtin_cpu_supports("bmi2") &&
              __builtin_cpu_supports("fma");
     },
     HWY_CHOOSE_AVX2(BrightPixelsOfBlock), false},
    {"SSE4", [] { return __builtin_cpu_supports("sse4.2") && __builtin_cpu_supports("pclmul") && __builtin_cpu_supports("aes"); },
     HWY_CHOOSE_SSE4(BrightPixelsOfBlock), false},
    {"SSSE3", [] { return __builtin_cpu_supports("ssse3") != 0; }, HWY_CHOOSE_SSSE3(BrightPixelsOfBlock), false},
    {"EMU128", [] { return true; }, HWY_CHOOSE_FALLBACK(BrightPixelsOfBlock), false},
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

int brightPixelsOfBlock(const std::uint8_t* block, std::size_t step, int rows, int width, int channels, int red, int threshold,
                        int prefetch_rows, const PixelRowTables& tables, const BrightPixels& out) {
  return chosenTarget()->classify(block, step, rows, width, channels, red, threshold, prefetch_rows, tables, out);
}

// Every pixel, and whole vectors of the widest instruction set (AVX-512: 16 lanes of 32 bits) past
// the last.
std::size_t pixelBlockBufferSize(int width, int rows) { return static_cast<std::size_t>(width) * rows + 64; }

const char* pixelPassTarget() { return chosenTarget()->name; }

bool pixelPassPrefixSums() { return chosenTarget()->prefix_sums; }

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
