// Marker extraction on synthetic images drawn here: anti-aliased discs of known sub-pixel centre
// and class, touching discs, interlaced (combed) discs, noise, every pixel format and row stride.
#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include <cmath>
#include <random>

#include "mirror_mocap/core/extraction.h"
#include "mirror_mocap/core/rig.h"

using namespace mirror_mocap::core;

namespace {

const double kClassColours[4][3] = {{1.0, 0.35, 0.6}, {0.3, 1.0, 0.75}, {0.25, 0.35, 1.0}, {0.7, 0.3, 1.0}};

std::vector<ColourClass> testClasses() {
  std::vector<ColourClass> c;
  const char* names[4] = {"pink", "cyan_green", "dark_blue", "purple"};
  for (int i = 0; i < 4; ++i)
    c.push_back({names[i], {normalisedColour(kClassColours[i][0], kClassColours[i][1], kClassColours[i][2])}});
  return c;
}

RigConfig testRig() { return loadRig(MIRROR_MOCAP_SOURCE_DIR "/config/rig.yaml"); }

struct Disc {
  double x, y, radius;
  int cls;
  double peak = 230.0;  // brightest channel, grey levels
  // Foreshortening: the disc is compressed to `squash` of its size along direction `angle` (an
  // ellipse of semi-axes radius and squash * radius).
  double squash = 1.0, angle = 0.0;
};

// Adds an anti-aliased disc (8x8 supersampled coverage) in BGR.
void drawDisc(cv::Mat& bgr, const Disc& d) {
  const int x0 = static_cast<int>(std::floor(d.x - d.radius - 1)), x1 = static_cast<int>(std::ceil(d.x + d.radius + 1));
  const int y0 = static_cast<int>(std::floor(d.y - d.radius - 1)), y1 = static_cast<int>(std::ceil(d.y + d.radius + 1));
  const double* rgb = kClassColours[d.cls];
  const double scale = d.peak / std::max({rgb[0], rgb[1], rgb[2]});
  for (int y = std::max(0, y0); y <= std::min(bgr.rows - 1, y1); ++y) {
    for (int x = std::max(0, x0); x <= std::min(bgr.cols - 1, x1); ++x) {
      int inside = 0;
      for (int sy = 0; sy < 8; ++sy)
        for (int sx = 0; sx < 8; ++sx) {
          const double px = x - 0.5 + (sx + 0.5) / 8.0 - d.x, py = y - 0.5 + (sy + 0.5) / 8.0 - d.y;
          const double along = (px * std::cos(d.angle) + py * std::sin(d.angle)) / d.squash;
          const double across = -px * std::sin(d.angle) + py * std::cos(d.angle);
          inside += along * along + across * across <= d.radius * d.radius;
        }
      if (!inside) continue;
      const double cover = inside / 64.0;
      cv::Vec3b& p = bgr.at<cv::Vec3b>(y, x);
      for (int c = 0; c < 3; ++c) p[2 - c] = cv::saturate_cast<std::uint8_t>(p[2 - c] + cover * scale * rgb[c]);
    }
  }
}

cv::Mat background(int width = 720, int height = 480) { return cv::Mat(height, width, CV_8UC3, cv::Scalar(12, 8, 10)); }

void addNoise(cv::Mat& bgr, double sigma, unsigned seed) {
  cv::Mat noise(bgr.size(), CV_16SC3);
  cv::theRNG().state = seed;
  cv::randn(noise, 0.0, sigma);
  cv::Mat out;
  bgr.convertTo(out, CV_16SC3);
  out += noise;
  out.convertTo(bgr, CV_8UC3);
}

// Well separated random discs (at least `spacing` px apart) inside the image margins.
std::vector<Disc> randomDiscs(int n, double radius, double spacing, unsigned seed, int width = 720, int height = 480) {
  std::mt19937 rng(seed);
  const RigConfig rig = testRig();
  std::uniform_real_distribution<double> ux(10, width - 10), uy(10, height - 10);
  std::vector<Disc> discs;
  while (static_cast<int>(discs.size()) < n) {
    Disc d{ux(rng), uy(rng), radius, static_cast<int>(discs.size() % 4)};
    bool ok = true;
    for (const auto& e : discs) ok = ok && std::hypot(e.x - d.x, e.y - d.y) >= spacing;
    // Keep discs off the view borders so that each lies in one view.
    for (const auto& r : rig.view_regions)
      ok = ok && std::abs(d.x - r.x_min) > radius + 4 && std::abs(d.x - r.x_max) > radius + 4;
    if (ok) discs.push_back(d);
  }
  return discs;
}

// Matches every disc to the nearest blob; returns RMS centroid error, counts found/right class.
struct MatchResult {
  int found = 0, right_class = 0;
  double rms = 0.0;
};
MatchResult match(const std::vector<Disc>& discs, const BlobFrame& frame, double gate = 1.5) {
  MatchResult r;
  double sum2 = 0.0;
  for (const auto& d : discs) {
    double best = gate;
    const Blob* hit = nullptr;
    for (const auto& b : frame.blobs) {
      const double e = std::hypot(b.x - d.x, b.y - d.y);
      if (e < best) {
        best = e;
        hit = &b;
      }
    }
    if (!hit) continue;
    ++r.found;
    r.right_class += hit->colour_class == d.cls;
    sum2 += best * best;
  }
  r.rms = r.found ? std::sqrt(sum2 / r.found) : 0.0;
  return r;
}

}  // namespace

TEST(MarkerExtractor, FindsDiscsWithSubPixelCentroids) {
  MarkerExtractor ex(testClasses(), testRig(), ExtractionParams());
  const auto discs = randomDiscs(200, 2.0, 12.0, 3);
  cv::Mat img = background();
  for (const auto& d : discs) drawDisc(img, d);
  BlobFrame out;
  ex.extract(img, PixelFormat::Bgr8, out);
  EXPECT_EQ(out.image_width, 720);
  EXPECT_EQ(out.image_height, 480);
  EXPECT_EQ(out.blobs.size(), discs.size());
  const MatchResult m = match(discs, out);
  EXPECT_EQ(m.found, static_cast<int>(discs.size()));
  EXPECT_EQ(m.right_class, static_cast<int>(discs.size()));
  EXPECT_LT(m.rms, 0.05);
  for (const auto& b : out.blobs) {
    EXPECT_GE(b.area, 9.0f);
    EXPECT_LE(b.area, 21.0f);
    EXPECT_GT(b.intensity, 0.3f);
    EXPECT_LE(b.intensity, 1.0f);
  }
}

TEST(MarkerExtractor, NoiseKeepsCountsAndAccuracy) {
  MarkerExtractor ex(testClasses(), testRig(), ExtractionParams());
  const auto discs = randomDiscs(300, 1.8, 10.0, 4);
  cv::Mat img = background();
  for (const auto& d : discs) drawDisc(img, d);
  addNoise(img, 4.0, 11);
  BlobFrame out;
  ex.extract(img, PixelFormat::Bgr8, out);
  EXPECT_EQ(out.blobs.size(), discs.size());
  const MatchResult m = match(discs, out);
  EXPECT_EQ(m.found, static_cast<int>(discs.size()));
  EXPECT_EQ(m.right_class, static_cast<int>(discs.size()));
  EXPECT_LT(m.rms, 0.12);
}

TEST(MarkerExtractor, AllPixelFormatsAndStridesGiveTheSameBlobs) {
  MarkerExtractor ex(testClasses(), testRig(), ExtractionParams());
  const auto discs = randomDiscs(100, 2.2, 12.0, 5);
  cv::Mat bgr = background();
  for (const auto& d : discs) drawDisc(bgr, d);
  addNoise(bgr, 2.0, 5);
  BlobFrame ref;
  ex.extract(bgr, PixelFormat::Bgr8, ref);
  ASSERT_EQ(ref.blobs.size(), discs.size());

  cv::Mat rgb, bgra, rgba;
  cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
  cv::cvtColor(bgr, bgra, cv::COLOR_BGR2BGRA);
  cv::cvtColor(bgr, rgba, cv::COLOR_BGR2RGBA);
  // A padded buffer whose rows are longer than the image (a non-contiguous view, no copy made).
  cv::Mat padded(bgr.rows + 2, bgr.cols + 7, CV_8UC3, cv::Scalar(255, 255, 255));
  cv::Mat strided = padded(cv::Rect(3, 1, bgr.cols, bgr.rows));
  bgr.copyTo(strided);
  ASSERT_FALSE(strided.isContinuous());
  // Opaque alpha must not count as brightness: an alpha of 255 everywhere.
  struct Case {
    const cv::Mat* image;
    PixelFormat format;
  } cases[] = {
      {&rgb, PixelFormat::Rgb8}, {&bgra, PixelFormat::Bgra8}, {&rgba, PixelFormat::Rgba8}, {&strided, PixelFormat::Bgr8}};
  for (const auto& c : cases) {
    BlobFrame out;
    ex.extract(*c.image, c.format, out);
    ASSERT_EQ(out.blobs.size(), ref.blobs.size());
    for (size_t i = 0; i < out.blobs.size(); ++i) {
      EXPECT_DOUBLE_EQ(out.blobs[i].x, ref.blobs[i].x);
      EXPECT_DOUBLE_EQ(out.blobs[i].y, ref.blobs[i].y);
      EXPECT_EQ(out.blobs[i].area, ref.blobs[i].area);
      EXPECT_EQ(out.blobs[i].colour_class, ref.blobs[i].colour_class);
      EXPECT_EQ(out.blobs[i].view, ref.blobs[i].view);
    }
  }
  // The wrong channel order swaps pink (red-heavy) and dark blue (blue-heavy) pixels.
  BlobFrame swapped;
  ex.extract(rgb, PixelFormat::Bgr8, swapped);
  int differ = 0;
  for (size_t i = 0; i < std::min(swapped.blobs.size(), ref.blobs.size()); ++i)
    differ += swapped.blobs[i].colour_class != ref.blobs[i].colour_class;
  EXPECT_GT(differ, 20);
}

TEST(MarkerExtractor, TouchingDiscsOfDifferentClassesStaySeparate) {
  MarkerExtractor ex(testClasses(), testRig(), ExtractionParams());
  cv::Mat img = background();
  const std::vector<Disc> discs = {
      {300.3, 200.6, 2.0, 0}, {304.2, 200.4, 2.0, 2}, {320.5, 250.5, 2.0, 1}, {320.7, 254.4, 2.0, 3}};
  for (const auto& d : discs) drawDisc(img, d);
  BlobFrame out;
  ex.extract(img, PixelFormat::Bgr8, out);
  ASSERT_EQ(out.blobs.size(), 4u);
  const MatchResult m = match(discs, out);
  EXPECT_EQ(m.found, 4);
  EXPECT_EQ(m.right_class, 4);
  // Their anti-aliased rims mix colours, which shifts centroids a little.
  EXPECT_LT(m.rms, 0.25);
}

// Same-class blobs closer than the split distance are one marker (fragments; the method assumes
// same-class markers are further apart than that); further apart, two, whether they touch or not.
TEST(MarkerExtractor, SameClassDiscsAreOneBlobOnlyCloserThanTheSplitDistance) {
  MarkerExtractor ex(testClasses(), testRig(), ExtractionParams());
  {
    cv::Mat img = background();
    drawDisc(img, {300.0, 200.0, 1.8, 1});
    drawDisc(img, {302.2, 200.0, 1.8, 1});
    BlobFrame out;
    ex.extract(img, PixelFormat::Bgr8, out);
    ASSERT_EQ(out.blobs.size(), 1u);
    EXPECT_NEAR(out.blobs[0].x, 301.1, 0.05);
    EXPECT_NEAR(out.blobs[0].y, 200.0, 0.05);
  }
  for (const double x2 : {303.6, 304.0, 305.0}) {  // touching at 3.6, a gap of 0.4 and 2 px
    cv::Mat img = background();
    const std::vector<Disc> discs = {{300.0, 200.0, 1.5 + 0.3 * (x2 < 304.5), 1}, {x2, 200.0, 1.5 + 0.3 * (x2 < 304.5), 1}};
    for (const auto& d : discs) drawDisc(img, d);
    BlobFrame out;
    ex.extract(img, PixelFormat::Bgr8, out);
    ASSERT_EQ(out.blobs.size(), 2u) << x2;
    const MatchResult m = match(discs, out);
    EXPECT_EQ(m.found, 2) << x2;
    EXPECT_LT(m.rms, x2 < 303.8 ? 0.3 : 0.05) << x2;
  }
}

// Same-class markers further apart than the merge distance whose blurred rims touch form one blob
// after PCCL and merging; its second moments show two discs, and it is split back into them. On
// the anti-diagonal PCCL can cut the pair into two fragments that each hold pixels of both discs;
// they are then reported as two blobs but up to ~0.7 px off.
TEST(MarkerExtractor, TouchingSameClassDiscsBeyondTheMergeDistanceAreSplit) {
  MarkerExtractor ex(testClasses(), testRig(), ExtractionParams());
  const struct { double angle, max_rms; } cases[] = {{0.0, 0.3}, {0.7, 0.3}, {1.5708, 0.3}, {2.4, 0.8}};
  for (const auto& c : cases) {
    cv::Mat img = background();
    const double dx = 2.4 * std::cos(c.angle), dy = 2.4 * std::sin(c.angle);
    const std::vector<Disc> discs = {{300.3 - dx, 200.2 - dy, 2.2, 3}, {300.3 + dx, 200.2 + dy, 2.2, 3}};
    for (const auto& d : discs) drawDisc(img, d);
    BlobFrame out;
    ex.extract(img, PixelFormat::Bgr8, out);
    ASSERT_EQ(out.blobs.size(), 2u) << c.angle;
    const MatchResult m = match(discs, out, 1.0);
    EXPECT_EQ(m.found, 2) << c.angle;
    EXPECT_EQ(m.right_class, 2);
    EXPECT_LT(m.rms, c.max_rms) << c.angle;
    if (c.max_rms < 0.5) {
      EXPECT_EQ(ex.lastStats().split, 1u) << c.angle;
    }
  }
}

// Same-class markers that overlap in the image (crowded at the face's silhouette) are one PCCL
// component; closer than the merge distance but at least the split distance apart, they are still
// two markers.
TEST(MarkerExtractor, OverlappingSameClassDiscsAreSplit) {
  MarkerExtractor ex(testClasses(), testRig(), ExtractionParams());
  for (const double separation : {2.8, 3.3}) {
    for (const double angle : {0.0, 0.7, 1.5708}) {
      cv::Mat img = background();
      const double dx = 0.5 * separation * std::cos(angle), dy = 0.5 * separation * std::sin(angle);
      const std::vector<Disc> discs = {{300.3 - dx, 200.2 - dy, 2.2, 3}, {300.3 + dx, 200.2 + dy, 2.2, 3}};
      for (const auto& d : discs) drawDisc(img, d);
      BlobFrame out;
      ex.extract(img, PixelFormat::Bgr8, out);
      ASSERT_EQ(out.blobs.size(), 2u) << separation << " " << angle;
      const MatchResult m = match(discs, out, 1.0);
      EXPECT_EQ(m.found, 2) << separation << " " << angle;
      EXPECT_LT(m.rms, 0.5) << separation << " " << angle;
      EXPECT_EQ(ex.lastStats().split, 1u);
    }
  }
}

// Two overlapping markers of unequal brightness (one more face-on or better lit): the blob's
// weighted centroid lies nearer the brighter one, but each part is placed on its own marker.
TEST(MarkerExtractor, UnequalOverlappingDiscsAreSplitAtTheirOwnCentres) {
  MarkerExtractor ex(testClasses(), testRig(), ExtractionParams());
  double worst = 0.0, sum_squares = 0.0;
  int parts = 0;
  for (const double dimmer : {160.0, 120.0})
    for (const double separation : {3.3, 3.8, 4.4})
      for (const double angle : {0.0, 0.7, 1.5708, 2.4}) {
        cv::Mat img = background();
        const double dx = 0.5 * separation * std::cos(angle), dy = 0.5 * separation * std::sin(angle);
        const std::vector<Disc> discs = {{300.3 - dx, 200.2 - dy, 2.2, 3, 240.0}, {300.3 + dx, 200.2 + dy, 2.2, 3, dimmer}};
        for (const auto& d : discs) drawDisc(img, d);
        BlobFrame out;
        ex.extract(img, PixelFormat::Bgr8, out);
        ASSERT_EQ(out.blobs.size(), 2u) << dimmer << " " << separation << " " << angle;
        for (const Disc& d : discs) {
          double nearest = 1e9;
          for (const Blob& b : out.blobs) nearest = std::min(nearest, std::hypot(b.x - d.x, b.y - d.y));
          worst = std::max(worst, nearest);
          sum_squares += nearest * nearest;
          ++parts;
        }
      }
  const double rms = std::sqrt(sum_squares / parts);
  std::printf("[extraction] unequal overlapping pairs: part error RMS %.3f px, worst %.3f px\n", rms, worst);
  // Split at the midpoint: 0.80 px RMS, worst 1.45 px.
  EXPECT_LT(rms, 0.3);
  EXPECT_LT(worst, 0.5);
}

// At the face's silhouette, neighbours of one class overlap in a row, foreshortened or not: the
// blob's pixel profile along its axis shows each, and it is split into as many.
TEST(MarkerExtractor, RowsOfOverlappingSameClassDiscsAreSplitIntoEach) {
  MarkerExtractor ex(testClasses(), testRig(), ExtractionParams());
  for (const double squash : {1.0, 0.5})
    for (const int count : {3, 4})
      for (const double angle : {0.0, 0.4, 1.5708, 2.4}) {
        cv::Mat img = background();
        std::vector<Disc> discs;
        for (int j = 0; j < count; ++j) {
          const double t = 3.4 * (j - 0.5 * (count - 1));
          discs.push_back({300.3 + t * std::cos(angle), 200.2 + t * std::sin(angle), 2.0, 1, 230.0, squash, angle + 1.5708});
        }
        for (const auto& d : discs) drawDisc(img, d);
        BlobFrame out;
        ex.extract(img, PixelFormat::Bgr8, out);
        ASSERT_EQ(out.blobs.size(), discs.size()) << squash << " " << count << " " << angle;
        const MatchResult m = match(discs, out, 1.0);
        EXPECT_EQ(m.found, count) << squash << " " << count << " " << angle;
        EXPECT_LT(m.rms, 0.5) << squash << " " << count << " " << angle;
        EXPECT_EQ(ex.lastStats().split, 1u);
      }
}

// A marker of the same class beside a row, apart from it but inside the window the row's pixels
// are looked at again in, is a blob of its own: the row's split must not count it as one more
// peak (a second blob on that marker) or pull the row's end towards it.
TEST(MarkerExtractor, ASameClassMarkerBesideARowIsNotSplitFromTheRow) {
  MarkerExtractor ex(testClasses(), testRig(), ExtractionParams());
  for (const double side : {-1.0, 1.0})
    for (const double angle : {0.0, 0.4, 1.5708, 2.4}) {
      cv::Mat img = background();
      const double ux = std::cos(angle), uy = std::sin(angle), nx = -uy, ny = ux;
      std::vector<Disc> discs;
      for (int j = 0; j < 3; ++j) {
        const double t = 3.4 * (j - 1);
        discs.push_back({300.3 + t * ux, 200.2 + t * uy, 2.0, 1, 230.0});
      }
      // Beyond the row's end along it and to one side: 6 px from the end marker, no pixel touching.
      const double along = 3.4 + 3.3, across = 5.0 * side;
      discs.push_back({300.3 + along * ux + across * nx, 200.2 + along * uy + across * ny, 2.0, 1, 230.0});
      for (const auto& d : discs) drawDisc(img, d);
      BlobFrame out;
      ex.extract(img, PixelFormat::Bgr8, out);
      EXPECT_EQ(out.blobs.size(), discs.size()) << side << " " << angle;
      const MatchResult m = match(discs, out, 1.0);
      EXPECT_EQ(m.found, 4) << side << " " << angle;
      EXPECT_LT(m.rms, 0.5) << side << " " << angle;
      for (std::size_t i = 0; i < out.blobs.size(); ++i)
        for (std::size_t j = i + 1; j < out.blobs.size(); ++j)
          EXPECT_GT(std::hypot(out.blobs[i].x - out.blobs[j].x, out.blobs[i].y - out.blobs[j].y), 2.0)
              << side << " " << angle << ": blobs " << i << " and " << j;
    }
}

// A single marker seen obliquely is an ellipse; however thin, its second moments look like two
// discs less than half its diameter apart, under the split distance: it stays one blob.
TEST(MarkerExtractor, ForeshortenedSingleDiscsAreNotSplit) {
  MarkerExtractor ex(testClasses(), testRig(), ExtractionParams());
  for (const double radius : {2.0, 2.2, 2.4})
    for (const double squash : {0.3, 0.5, 0.8})
      for (const double angle : {0.0, 0.7, 1.5708, 2.4}) {
        cv::Mat img = background();
        const std::vector<Disc> discs = {{300.3, 200.2, radius, 2, 230.0, squash, angle}};
        drawDisc(img, discs[0]);
        BlobFrame out;
        ex.extract(img, PixelFormat::Bgr8, out);
        ASSERT_EQ(out.blobs.size(), 1u) << radius << " " << squash << " " << angle;
        EXPECT_EQ(ex.lastStats().split, 0u);
        EXPECT_EQ(match(discs, out, 0.5).found, 1) << radius << " " << squash << " " << angle;
      }
}

// Interlaced video: the odd field is a field period later, so a moving disc appears as two combs
// shifted sideways. They are one marker.
TEST(MarkerExtractor, InterlacedCombsAreOneBlob) {
  MarkerExtractor ex(testClasses(), testRig(), ExtractionParams());
  const auto discs = randomDiscs(150, 2.2, 14.0, 8);
  cv::Mat even = background(), odd = background();
  for (const auto& d : discs) {
    drawDisc(even, d);
    Disc moved = d;
    moved.x += 2.5;  // ~75 px/s at 30 fps
    drawDisc(odd, moved);
  }
  cv::Mat combed = even.clone();
  for (int y = 1; y < combed.rows; y += 2) odd.row(y).copyTo(combed.row(y));
  BlobFrame out;
  ex.extract(combed, PixelFormat::Bgr8, out);
  // The fields of each comb touch (joined) or lie apart (merged); neither is split.
  EXPECT_GT(ex.lastStats().joined + ex.lastStats().merged, 0u);
  EXPECT_EQ(ex.lastStats().split, 0u);
  EXPECT_EQ(out.blobs.size(), discs.size());
  std::vector<Disc> centres = discs;
  for (auto& d : centres) d.x += 1.25;  // half way between the fields
  const MatchResult m = match(centres, out);
  EXPECT_EQ(m.found, static_cast<int>(discs.size()));
  EXPECT_EQ(m.right_class, static_cast<int>(discs.size()));
  EXPECT_LT(m.rms, 0.3);
}

// PCCL gives a "V" two labels (the arms meet only below their first rows); where they touch the
// pair is noted and joined, with merging off too.
TEST(MarkerExtractor, PcclSplitLabelsAreMerged) {
  MarkerExtractor ex(testClasses(), testRig(), ExtractionParams());
  cv::Mat img = background();
  const cv::Vec3b pink(150, 90, 255);
  for (auto [x, y] : std::vector<std::pair<int, int>>{{300, 100}, {304, 100}, {301, 101}, {303, 101}, {302, 102}, {302, 103}})
    img.at<cv::Vec3b>(y, x) = pink;
  BlobFrame out;
  ex.extract(img, PixelFormat::Bgr8, out);
  EXPECT_EQ(ex.lastStats().components, 2u);
  EXPECT_EQ(ex.lastStats().joined, 1u);
  ASSERT_EQ(out.blobs.size(), 1u);
  EXPECT_EQ(out.blobs[0].area, 6.0f);
  EXPECT_NEAR(out.blobs[0].x, 302.0, 1e-9);
  EXPECT_NEAR(out.blobs[0].y, (100 * 2 + 101 * 2 + 102 + 103) / 6.0, 1e-9);
  EXPECT_EQ(out.blobs[0].colour_class, 0);

  ExtractionParams no_merge;
  no_merge.merge_distance = 0.0;
  no_merge.split_distance = 0.0;
  no_merge.min_area = 1;
  ex.setParams(no_merge);
  ex.extract(img, PixelFormat::Bgr8, out);
  ASSERT_EQ(out.blobs.size(), 1u);
  EXPECT_EQ(out.blobs[0].area, 6.0f);
  EXPECT_EQ(ex.lastStats().merged, 0u);
}

// A crowded image puts many fragments in the same rows: merging pairs each fragment with those
// within the merge distance whatever their order in the row, across rows either way, and with no
// fragment beyond it. Rows of 2x2 fragment pairs: offset (3, 2), (3, 0) and (-3, 2) merge (3.6 and
// 3 px apart), (4, 2) does not (4.5 px).
TEST(MarkerExtractor, MergesFragmentsWithinTheMergeDistanceInCrowdedRows) {
  ExtractionParams params;
  params.split_distance = 0.0;  // a merged pair stays one blob
  MarkerExtractor ex(testClasses(), testRig(), params);
  cv::Mat img = background();
  const cv::Vec3b pink(150, 90, 255);
  auto square = [&](int x, int y) {
    for (int dy = 0; dy < 2; ++dy)
      for (int dx = 0; dx < 2; ++dx) img.at<cv::Vec3b>(y + dy, x + dx) = pink;
  };
  const int offsets[4][2] = {{3, 2}, {4, 2}, {3, 0}, {-3, 2}};
  int merging = 0, apart = 0;
  for (int row = 0; row < 6; ++row) {
    for (int k = 0; k < 20; ++k) {
      const int x = 218 + 14 * k, y = 100 + 8 * row;
      const int* o = offsets[(k + row) % 4];
      square(x, y);
      square(x + o[0], y + o[1]);
      (o[0] == 4 ? apart : merging) += 1;
    }
  }
  BlobFrame out;
  ex.extract(img, PixelFormat::Bgr8, out);
  EXPECT_EQ(ex.lastStats().joined, 0u);
  EXPECT_EQ(ex.lastStats().merged, static_cast<std::size_t>(merging));
  ASSERT_EQ(out.blobs.size(), static_cast<std::size_t>(merging + 2 * apart));
  int merged_blobs = 0;
  for (const Blob& b : out.blobs) merged_blobs += b.area == 8.0f ? 1 : 0;
  EXPECT_EQ(merged_blobs, merging);
}

// A frame as dense as thousands of markers: merging then sorts the fragments into bands of
// columns as well as rows, and a fragment must still meet those across a band's edge, in the
// first pass and in the next. Rows of fragment pairs as above (offset (4, 2) stays apart), and
// rows of the three fragments of the next test (the third joins in the second pass), 14 px apart
// so that they fall at every place across the bands, over all three views.
TEST(MarkerExtractor, MergesAcrossColumnBandsInADenseFrame) {
  ExtractionParams params;
  params.split_distance = 0.0;
  const RigConfig rig = testRig();
  MarkerExtractor ex(testClasses(), rig, params);
  cv::Mat img = background();
  const cv::Vec3b pink(150, 90, 255);
  auto rect = [&](int x0, int y0, int w, int h) {
    for (int y = y0; y < y0 + h; ++y)
      for (int x = x0; x < x0 + w; ++x) img.at<cv::Vec3b>(y, x) = pink;
  };
  // Whole patterns only (x - 3 .. x + 5), inside one view.
  auto insideOneView = [&](int x, int y) {
    for (const ImageRegion& r : rig.view_regions) {
      if (r.contains(x - 5, y) && r.contains(x + 7, y)) return true;
    }
    return false;
  };
  const int offsets[4][2] = {{3, 2}, {4, 2}, {3, 0}, {-3, 2}};
  int merging = 0, apart = 0, triples = 0, fragments = 0;
  for (int row = 0; 4 + 10 * row + 6 <= img.rows; ++row) {
    const int y = 4 + 10 * row;
    for (int k = 0; 5 + 14 * k + 6 <= img.cols; ++k) {
      const int x = 5 + 14 * k;
      if (!insideOneView(x, y)) continue;
      if (row % 2 == 0) {
        const int* o = offsets[(k + row / 2) % 4];
        rect(x, y, 2, 2);
        rect(x + o[0], y + o[1], 2, 2);
        (o[0] == 4 ? apart : merging) += 1;
        fragments += 2;
      } else {
        rect(x, y, 2, 2);
        rect(x + 3, y + 2, 2, 2);
        rect(x - 1, y + 4, 3, 2);
        ++triples;
        fragments += 3;
      }
    }
  }
  ASSERT_GT(fragments, 4000);  // dense enough for bands (a window of 5 rows holds over 24)
  BlobFrame out;
  ex.extract(img, PixelFormat::Bgr8, out);
  EXPECT_EQ(ex.lastStats().components, static_cast<std::size_t>(fragments));
  EXPECT_EQ(ex.lastStats().joined, 0u);
  EXPECT_EQ(ex.lastStats().merged, static_cast<std::size_t>(merging + 2 * triples));
  ASSERT_EQ(out.blobs.size(), static_cast<std::size_t>(merging + 2 * apart + triples));
  int merged_pairs = 0, merged_triples = 0;
  for (const Blob& b : out.blobs) {
    merged_pairs += b.area == 8.0f ? 1 : 0;
    merged_triples += b.area == 14.0f ? 1 : 0;
  }
  EXPECT_EQ(merged_pairs, merging);
  EXPECT_EQ(merged_triples, triples);
}

// Merging moves a centroid, which may bring a third fragment within the merge distance (4 px)
// in a later pass: fragments A and B (3.6 px apart) merge first, and C, 4.03 px from each of them
// but 3.6 px from their merged centroid, joins in the next pass, whether it lies below the pair
// (a later row) or above it.
TEST(MarkerExtractor, AMergedFragmentReachesAThirdInTheNextPass) {
  ExtractionParams params;
  params.split_distance = 0.0;
  MarkerExtractor ex(testClasses(), testRig(), params);
  cv::Mat img = background();
  const cv::Vec3b pink(150, 90, 255);
  auto rect = [&](int x0, int y0, int w, int h) {
    for (int y = y0; y < y0 + h; ++y)
      for (int x = x0; x < x0 + w; ++x) img.at<cv::Vec3b>(y, x) = pink;
  };
  // Below: A (300.5, 200.5), B (303.5, 202.5), C (300, 204.5).
  rect(300, 200, 2, 2);
  rect(303, 202, 2, 2);
  rect(299, 204, 3, 2);
  // Above, mirrored in y and 40 px to the right: C is in the earliest rows.
  rect(340, 304, 2, 2);
  rect(343, 302, 2, 2);
  rect(339, 300, 3, 2);
  BlobFrame out;
  ex.extract(img, PixelFormat::Bgr8, out);
  EXPECT_EQ(ex.lastStats().components, 6u);
  EXPECT_EQ(ex.lastStats().merged, 4u);
  ASSERT_EQ(out.blobs.size(), 2u);
  for (const Blob& b : out.blobs) EXPECT_EQ(b.area, 14.0f);
}

TEST(MarkerExtractor, SmallDimAndOutsideBlobsAreDropped) {
  ExtractionParams params;
  MarkerExtractor ex(testClasses(), testRig(), params);
  cv::Mat img = background();
  const cv::Vec3b pink(150, 90, 255);
  // 3 px: noise; 4 px: kept.
  img.at<cv::Vec3b>(100, 300) = img.at<cv::Vec3b>(100, 301) = img.at<cv::Vec3b>(101, 300) = pink;
  img.at<cv::Vec3b>(200, 300) = img.at<cv::Vec3b>(200, 301) = img.at<cv::Vec3b>(201, 300) = img.at<cv::Vec3b>(201, 301) = pink;
  // A disc below the brightness threshold (peak 50 < 0.25 * 255).
  Disc dim{400.0, 300.0, 2.5, 2, 50.0};
  drawDisc(img, dim);
  BlobFrame out;
  ex.extract(img, PixelFormat::Bgr8, out);
  ASSERT_EQ(out.blobs.size(), 1u);
  EXPECT_EQ(out.blobs[0].area, 4.0f);
  EXPECT_NEAR(out.blobs[0].y, 200.5, 1e-9);
  EXPECT_EQ(ex.lastStats().dropped_small, 1u);
  // A lower threshold finds the dim disc.
  params.brightness_threshold = 0.1;
  ex.setParams(params);
  ex.extract(img, PixelFormat::Bgr8, out);
  EXPECT_EQ(out.blobs.size(), 2u);
  // A rig whose views leave a gap: blobs there are dropped.
  RigConfig rig = testRig();
  rig.view_regions[0].y_min = 150.0;
  MarkerExtractor gap(testClasses(), rig, ExtractionParams());
  gap.extract(img, PixelFormat::Bgr8, out);
  EXPECT_EQ(out.blobs.size(), 1u);
  EXPECT_EQ(gap.lastStats().outside_views, 0u);
  img.at<cv::Vec3b>(50, 300) = img.at<cv::Vec3b>(50, 301) = img.at<cv::Vec3b>(51, 300) = img.at<cv::Vec3b>(51, 301) = pink;
  gap.extract(img, PixelFormat::Bgr8, out);
  EXPECT_EQ(out.blobs.size(), 1u);
  EXPECT_EQ(gap.lastStats().outside_views, 1u);
}

TEST(MarkerExtractor, ViewsFollowTheRigRegions) {
  MarkerExtractor ex(testClasses(), testRig(), ExtractionParams());
  cv::Mat img = background();
  const std::vector<Disc> discs = {
      {100.0, 240.0, 2.0, 0}, {360.0, 240.0, 2.0, 1}, {600.0, 240.0, 2.0, 2}, {716.0, 470.0, 2.0, 3}};
  for (const auto& d : discs) drawDisc(img, d);
  BlobFrame out;
  ex.extract(img, PixelFormat::Bgr8, out);
  ASSERT_EQ(out.blobs.size(), 4u);
  std::sort(out.blobs.begin(), out.blobs.end(), [](const Blob& a, const Blob& b) { return a.x < b.x; });
  EXPECT_EQ(out.blobs[0].view, View::LeftMirror);
  EXPECT_EQ(out.blobs[1].view, View::Frontal);
  EXPECT_EQ(out.blobs[2].view, View::RightMirror);
  EXPECT_EQ(out.blobs[3].view, View::RightMirror);
}

TEST(MarkerExtractor, RejectsBadImagesAndParams) {
  MarkerExtractor ex(testClasses(), testRig(), ExtractionParams());
  BlobFrame out;
  EXPECT_THROW(ex.extract(cv::Mat(), PixelFormat::Bgr8, out), std::invalid_argument);
  EXPECT_THROW(ex.extract(cv::Mat(10, 10, CV_8UC3), PixelFormat::Rgba8, out), std::invalid_argument);
  EXPECT_THROW(ex.extract(cv::Mat(10, 10, CV_8UC4), PixelFormat::Rgb8, out), std::invalid_argument);
  EXPECT_THROW(ex.extract(cv::Mat(10, 10, CV_16UC3), PixelFormat::Bgr8, out), std::invalid_argument);
  ExtractionParams p;
  p.brightness_threshold = 0.0;
  EXPECT_THROW(ex.setParams(p), std::invalid_argument);
  p = ExtractionParams();
  p.min_area = 0;
  EXPECT_THROW(ex.setParams(p), std::invalid_argument);
  p = ExtractionParams();
  p.merge_distance = std::nan("");
  EXPECT_THROW(ex.setParams(p), std::invalid_argument);
  p = ExtractionParams();
  p.split_distance = -1.0;
  EXPECT_THROW(ex.setParams(p), std::invalid_argument);
  p.split_distance = std::numeric_limits<double>::infinity();
  EXPECT_THROW(ex.setParams(p), std::invalid_argument);
  PixelFormat f;
  EXPECT_TRUE(pixelFormatFromEncoding("rgba8", &f));
  EXPECT_EQ(f, PixelFormat::Rgba8);
  EXPECT_FALSE(pixelFormatFromEncoding("mono8", &f));
  EXPECT_FALSE(pixelFormatFromEncoding("bgr16", &f));
}

TEST(MarkerExtractor, DrawsBlobsInTheirClassColour) {
  const auto classes = testClasses();
  MarkerExtractor ex(classes, testRig(), ExtractionParams());
  cv::Mat img = background();
  drawDisc(img, {360.0, 240.0, 2.0, 1});
  BlobFrame out;
  ex.extract(img, PixelFormat::Bgr8, out);
  ASSERT_EQ(out.blobs.size(), 1u);
  cv::Mat canvas(480, 720, CV_8UC3, cv::Scalar(0, 0, 0));
  drawBlobs(canvas, out, classes);
  // The circle is drawn with the class's hue: green-dominant pixels around the blob.
  int greenish = 0;
  for (int y = 230; y < 250; ++y)
    for (int x = 350; x < 370; ++x) {
      const cv::Vec3b p = canvas.at<cv::Vec3b>(y, x);
      greenish += p[1] > 100 && p[1] > p[2] && p[1] > p[0];
    }
  EXPECT_GT(greenish, 5);
}

// Classes learned from one synthetic image (k-means in normalised colour) classify another image
// as well as the hand-written classes, and keep the reference's numbering and names.
TEST(ColourLearning, LearnedClassesClassifyAnotherImageAsWellAsHandWritten) {
  const auto reference = testClasses();
  cv::Mat train = background();
  for (const auto& d : randomDiscs(200, 2.0, 12.0, 21)) drawDisc(train, d);
  addNoise(train, 2.0, 21);
  std::vector<Eigen::Vector3f> colours;
  collectBrightColours(train, 0.3, 1, colours);
  ASSERT_GT(colours.size(), 1000u);
  ColourLearningOptions options;
  std::vector<int> counts;
  auto learned = learnColourClasses(colours, options, &counts);
  ASSERT_EQ(learned.size(), 4u);
  for (const auto& c : learned) EXPECT_EQ(c.samples.size(), static_cast<size_t>(options.samples_per_class));
  const auto distances = matchToReference(learned, reference, &counts);
  for (size_t c = 0; c < learned.size(); ++c) {
    EXPECT_EQ(learned[c].name, reference[c].name);
    EXPECT_LT(distances[c], 0.08) << learned[c].name;  // rims mix with the background; classes are > 0.3 apart
    EXPECT_GT(counts[c], static_cast<int>(colours.size()) / 8);
  }
  // Saved and loaded like a hand-written file.
  const std::string path = ::testing::TempDir() + "/learned_colours.yaml";
  saveColourClasses(learned, path);
  learned = loadColourClasses(path);

  const auto discs = randomDiscs(300, 1.8, 10.0, 22);
  cv::Mat test = background();
  for (const auto& d : discs) drawDisc(test, d);
  addNoise(test, 2.0, 22);
  BlobFrame by_hand, by_learned;
  MarkerExtractor(reference, testRig(), ExtractionParams()).extract(test, PixelFormat::Bgr8, by_hand);
  MarkerExtractor(learned, testRig(), ExtractionParams()).extract(test, PixelFormat::Bgr8, by_learned);
  const MatchResult h = match(discs, by_hand), l = match(discs, by_learned);
  EXPECT_EQ(h.right_class, static_cast<int>(discs.size()));
  EXPECT_GE(l.right_class, h.right_class);
  EXPECT_EQ(l.found, h.found);
  EXPECT_EQ(by_learned.blobs.size(), by_hand.blobs.size());

  EXPECT_THROW(learnColourClasses(std::vector<Eigen::Vector3f>(10, Eigen::Vector3f(1, 0, 0)), options), std::invalid_argument);
  auto three = learned;
  three.pop_back();
  EXPECT_THROW(matchToReference(three, reference), std::invalid_argument);
}
