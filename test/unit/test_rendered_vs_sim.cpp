// Closing the loop on the simulator: the same image statistics measured on the rendered clip and
// on the simulator's clip (default options and with the recording effects real footage shows):
// blob area and brightness, colour spread per class in normalised rgb, noise on skin and on the
// black surroundings; and the extraction figures on the simulator's clip with the same truth
// checks as on the render. With MIRROR_MOCAP_WRITE_FIGURES=DIR the side-by-side figures are written
// to DIR (docs/ holds the committed ones).
#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "mirror_mocap/core/colour_classes.h"
#include "mirror_mocap/core/extraction.h"
#include "mirror_mocap/sim/simulator.h"
#include "rendered_truth.h"

using namespace mirror_mocap::core;
namespace sim = mirror_mocap::sim;
namespace rt = rendered_truth;

namespace {

struct ClipStats {
  std::vector<double> areas, intensities;  // per blob
  double colour_spread[4] = {0, 0, 0, 0};  // RMS distance of class pixels from the class mean
  long class_pixels[4] = {0, 0, 0, 0};
  double skin_noise = 0.0, background_noise = 0.0;  // grey levels (robust sigma of a 3x3 high-pass)
  double skin_level = 0.0;                          // median grey level of skin
  double marker_peak = 0.0;                         // median of each blob's brightest channel peak
  std::vector<double> peak_to_mean;                 // per blob: centre pixel / mean brightness (shading)
  std::size_t frames = 0;
};

double median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}
double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<std::size_t>(q * v.size()))];
}

// Robust sigma of the residual from a 3x3 mean of the green channel, over pixels classified by
// their local level (no marker within 2 px), scaled to the sigma of white noise.
void measureNoise(const cv::Mat& bgr, double* skin, double* background, double* skin_level) {
  cv::Mat g, mean, peak;
  cv::extractChannel(bgr, g, 1);
  g.convertTo(g, CV_32F);
  cv::blur(g, mean, cv::Size(3, 3));
  cv::Mat grey_max;
  cv::Mat channels[3];
  cv::split(bgr, channels);
  cv::max(channels[0], channels[1], grey_max);
  cv::max(grey_max, channels[2], grey_max);
  cv::dilate(grey_max, peak, cv::Mat::ones(5, 5, CV_8U));
  std::vector<double> rs, rb, levels;
  for (int y = 2; y < bgr.rows - 2; y += 2)
    for (int x = 2; x < bgr.cols - 2; x += 2) {
      if (peak.at<uchar>(y, x) >= 60) continue;
      const double m = mean.at<float>(y, x);
      const double r = std::abs(g.at<float>(y, x) - m);
      if (m >= 12.0) {
        rs.push_back(r);
        levels.push_back(m);
      } else if (m < 4.0) {
        rb.push_back(r);
      }
    }
  // MAD of |r| -> sigma; r = n - mean of 9 (itself included): var = sigma^2 (1 - 1/9).
  const double k = 1.4826 / std::sqrt(8.0 / 9.0);
  *skin = k * median(rs);
  *background = k * median(rb);
  *skin_level = median(levels);
}

ClipStats measure(const std::vector<cv::Mat>& frames, const std::vector<ColourClass>& classes, const RigConfig& rig) {
  ClipStats s;
  MarkerExtractor extractor(classes, rig, ExtractionParams{});
  const ColourLookup& lookup = extractor.lookup();
  std::vector<Eigen::Vector3d> sum(4, Eigen::Vector3d::Zero());
  double sum_sq[4] = {0, 0, 0, 0};
  std::vector<double> skin, back, level, peaks;
  for (const cv::Mat& img : frames) {
    BlobFrame bf;
    extractor.extract(img, PixelFormat::Bgr8, bf);
    for (const Blob& b : bf.blobs) {
      s.areas.push_back(b.area);
      s.intensities.push_back(b.intensity);
      const int x = int(std::lround(b.x)), y = int(std::lround(b.y));
      const cv::Vec3b p = img.at<cv::Vec3b>(y, x);
      peaks.push_back(std::max({p[0], p[1], p[2]}));
      if (b.intensity > 0.0f) s.peak_to_mean.push_back(std::max({p[0], p[1], p[2]}) / (255.0 * b.intensity));
    }
    for (int y = 0; y < img.rows; ++y)
      for (int x = 0; x < img.cols; ++x) {
        const cv::Vec3b p = img.at<cv::Vec3b>(y, x);
        if (std::max({p[0], p[1], p[2]}) < 0.3 * 255) continue;
        const int c = lookup.classify(p[2], p[1], p[0]);
        if (c >= 4) continue;
        const Eigen::Vector3d n = normalisedColour(p[2], p[1], p[0]);
        sum[c] += n;
        sum_sq[c] += n.squaredNorm();
        ++s.class_pixels[c];
      }
    double a, b, l;
    measureNoise(img, &a, &b, &l);
    skin.push_back(a);
    back.push_back(b);
    level.push_back(l);
  }
  for (int c = 0; c < 4; ++c) {
    if (!s.class_pixels[c]) continue;
    const Eigen::Vector3d m = sum[c] / double(s.class_pixels[c]);
    s.colour_spread[c] = std::sqrt(std::max(0.0, sum_sq[c] / s.class_pixels[c] - m.squaredNorm()));
  }
  s.skin_noise = median(skin);
  s.background_noise = median(back);
  s.skin_level = median(level);
  s.marker_peak = median(peaks);
  s.frames = frames.size();
  return s;
}

void print(const char* name, const ClipStats& s) {
  std::printf(
      "[ compare ] %-22s blobs/frame %.1f | area px median %.1f p10 %.1f p90 %.1f | brightness median %.3f p10 %.3f "
      "p90 %.3f | peak grey %.0f | peak/mean %.3f | colour spread %.3f %.3f %.3f %.3f | noise skin %.2f (level %.1f) black "
      "%.2f\n",
      name, double(s.areas.size()) / std::max<std::size_t>(1, s.frames), median(s.areas), percentile(s.areas, 0.1),
      percentile(s.areas, 0.9), median(s.intensities), percentile(s.intensities, 0.1), percentile(s.intensities, 0.9),
      s.marker_peak, median(s.peak_to_mean), s.colour_spread[0], s.colour_spread[1], s.colour_spread[2], s.colour_spread[3],
      s.skin_noise, s.skin_level, s.background_noise);
}

// Simulated clip on the rendered clip's rig with the same real motion (JawMoCap from 4 s).
std::vector<cv::Mat> simulatedClip(const sim::SimOptions& options, int frames, int step) {
  sim::Simulator simulator(loadRig(rt::fixtureDir() + "/rig.yaml"), options);
  std::vector<cv::Mat> out;
  for (int k = 0; k < frames; k += step) {
    cv::Mat img;
    simulator.render(simulator.truth(static_cast<std::uint32_t>(k)), img);
    out.push_back(img);
  }
  return out;
}

sim::SimOptions clipOptions() {
  sim::SimOptions o;
  o.motion_file = MIRROR_MOCAP_TEST_DATA_DIR "/animface_bournemouth/JawMoCap.csv";
  o.motion_start_s = 4.0;
  o.head_rotation_deg = 10.0;
  o.head_translation_m = 0.01;
  return o;
}

// What the render shows and the default simulator lacks (measured below): sampling noise on the
// lit skin but little on black, wider blob edges (pixel filter), brighter markers.
sim::SimOptions realisticOptions() {
  sim::SimOptions o = clipOptions();
  o.noise_sigma = 1.4;
  o.skin_noise = 0.18;
  o.marker_edge_px = 2.5;
  o.marker_gain = 1.1;
  return o;
}

// And the render's half-sunk marker spheres, partly hidden by the skin where it tilts away.
sim::SimOptions sphereOptions() {
  sim::SimOptions o = realisticOptions();
  o.partial_occlusion = true;
  return o;
}

// Extraction on a simulated clip against the simulator's truth blobs, with the rendered clip's
// rules: uncrowded (no same-class truth blob within 5 px) truth blobs found within 1.5 px, RMS.
struct SimExtraction {
  double found = 0.0, centroid_rms_px = 0.0;
};
SimExtraction simExtraction(const sim::SimOptions& options, const char* name) {
  sim::Simulator simulator(loadRig(rt::fixtureDir() + "/rig.yaml"), options);
  MarkerExtractor extractor(loadColourClasses(MIRROR_MOCAP_SOURCE_DIR "/config/colours.yaml"), simulator.rig(),
                            ExtractionParams{});
  long visible = 0, found = 0, crowded = 0, blobs = 0, spurious = 0;
  double sq = 0.0;
  for (std::uint32_t k = 0; k < 180; k += 12) {
    const sim::FrameTruth truth = simulator.truth(k);
    cv::Mat img;
    simulator.render(truth, img);
    BlobFrame bf;
    extractor.extract(img, PixelFormat::Bgr8, bf);
    const BlobFrame tb = simulator.truthBlobs(truth);
    for (const Blob& t : tb.blobs) {
      bool is_crowded = false;
      for (const Blob& o : tb.blobs)
        is_crowded |= &o != &t && o.view == t.view && o.colour_class == t.colour_class && std::hypot(o.x - t.x, o.y - t.y) < 5.0;
      if (is_crowded) {
        ++crowded;
        continue;
      }
      ++visible;
      double best = 1.5;
      for (const Blob& b : bf.blobs)
        if (b.view == t.view && b.colour_class == t.colour_class) best = std::min(best, std::hypot(b.x - t.x, b.y - t.y));
      if (best < 1.5) ++found, sq += best * best;
    }
    for (const Blob& b : bf.blobs) {
      ++blobs;
      double nearest = 1e9;
      for (const Blob& t : tb.blobs)
        if (t.view == b.view) nearest = std::min(nearest, std::hypot(b.x - t.x, b.y - t.y));
      spurious += nearest > 3.0;
    }
  }
  std::printf("[ compare ] %-22s extraction: uncrowded %ld found %.4f centroid RMS %.3f px | crowded %.1f %% | spurious %.4f\n",
              name, visible, double(found) / visible, std::sqrt(sq / found), 100.0 * crowded / (crowded + visible),
              double(spurious) / blobs);
  EXPECT_GE(double(found) / visible, 0.99) << name;
  return {double(found) / visible, std::sqrt(sq / found)};
}

// A histogram panel (bars) of two samples over [lo, hi).
cv::Mat histogramPanel(const std::vector<double>& a, const std::vector<double>& b, double lo, double hi,
                       const std::string& title) {
  const int bins = 30, w = 360, h = 200;
  cv::Mat panel(h, w, CV_8UC3, cv::Scalar(255, 255, 255));
  auto hist = [&](const std::vector<double>& v) {
    std::vector<double> c(bins, 0.0);
    for (double x : v) {
      const int i = int((x - lo) / (hi - lo) * bins);
      if (i >= 0 && i < bins) c[i] += 1.0 / v.size();
    }
    return c;
  };
  const auto ha = hist(a), hb = hist(b);
  const double top = std::max(*std::max_element(ha.begin(), ha.end()), *std::max_element(hb.begin(), hb.end()));
  const double bw = double(w - 20) / bins;
  for (int i = 0; i < bins; ++i) {
    const int x = 10 + int(i * bw);
    const int ya = h - 25 - int(ha[i] / top * (h - 50)), yb = h - 25 - int(hb[i] / top * (h - 50));
    cv::rectangle(panel, cv::Point(x, ya), cv::Point(x + int(bw / 2) - 1, h - 25), cv::Scalar(40, 40, 200), cv::FILLED);
    cv::rectangle(panel, cv::Point(x + int(bw / 2), yb), cv::Point(x + int(bw) - 1, h - 25), cv::Scalar(200, 120, 40),
                  cv::FILLED);
  }
  cv::putText(panel, title, cv::Point(10, 18), cv::FONT_HERSHEY_SIMPLEX, 0.45, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  char range[64];
  std::snprintf(range, sizeof(range), "%g", lo);
  cv::putText(panel, range, cv::Point(8, h - 8), cv::FONT_HERSHEY_SIMPLEX, 0.4, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  std::snprintf(range, sizeof(range), "%g", hi);
  cv::putText(panel, range, cv::Point(w - 40, h - 8), cv::FONT_HERSHEY_SIMPLEX, 0.4, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  cv::putText(panel, "red: rendered  blue: simulated", cv::Point(150, 36), cv::FONT_HERSHEY_SIMPLEX, 0.4, cv::Scalar(0, 0, 0), 1,
              cv::LINE_AA);
  return panel;
}

void writeFigures(const std::string& dir, const cv::Mat& rendered, const cv::Mat& simulated, const ClipStats& r,
                  const ClipStats& s) {
  // The same part of the frontal face (nose and left cheek), 4x enlarged, side by side.
  const cv::Rect crop(300, 200, 90, 70);
  cv::Mat a, b;
  cv::resize(rendered(crop), a, cv::Size(), 4, 4, cv::INTER_NEAREST);
  cv::resize(simulated(crop), b, cv::Size(), 4, 4, cv::INTER_NEAREST);
  cv::Mat crops;
  cv::hconcat(a, b, crops);
  cv::putText(crops, "rendered (Cycles)", cv::Point(8, 20), cv::FONT_HERSHEY_SIMPLEX, 0.6, cv::Scalar(255, 255, 255), 1);
  cv::putText(crops, "simulated", cv::Point(a.cols + 8, 20), cv::FONT_HERSHEY_SIMPLEX, 0.6, cv::Scalar(255, 255, 255), 1);
  cv::Mat hists;
  cv::hconcat(histogramPanel(r.areas, s.areas, 0, 30, "blob area (px)"),
              histogramPanel(r.intensities, s.intensities, 0, 1, "blob brightness"), hists);
  cv::Mat padded(hists.rows, crops.cols, CV_8UC3, cv::Scalar(255, 255, 255));
  hists.copyTo(padded(cv::Rect(0, 0, std::min(hists.cols, crops.cols), hists.rows)));
  cv::Mat figure;
  cv::vconcat(crops, padded, figure);
  cv::imwrite(dir + "/rendered_vs_simulated.png", figure);
  cv::Mat frames;
  cv::hconcat(rendered, simulated, frames);
  cv::imwrite(dir + "/rendered_and_simulated_frames.png", frames);
}

TEST(RenderedVsSimulated, ImageStatistics) {
  SKIP_WITHOUT_RENDERED_CLIP();
  ASSERT_EQ(rt::frames().size(), 180u);
  const RigConfig rig = loadRig(rt::fixtureDir() + "/rig.yaml");
  std::vector<cv::Mat> rendered;
  for (std::size_t k = 0; k < rt::frames().size(); k += 12) rendered.push_back(rt::frames()[k]);
  const auto rendered_classes = loadColourClasses(rt::fixtureDir() + "/colours.yaml");
  const auto sim_classes = loadColourClasses(MIRROR_MOCAP_SOURCE_DIR "/config/colours.yaml");
  const ClipStats r = measure(rendered, rendered_classes, rig);
  const auto default_clip = simulatedClip(clipOptions(), 180, 12);
  const auto realistic_clip = simulatedClip(realisticOptions(), 180, 12);
  const ClipStats d = measure(default_clip, sim_classes, rig);
  const ClipStats s = measure(realistic_clip, sim_classes, rig);
  sim::SimOptions camcorder = realisticOptions();
  camcorder.chroma_subsampling = "4:1:1";
  camcorder.jpeg_quality = 90;
  const auto camcorder_clip = simulatedClip(camcorder, 180, 12);
  const ClipStats c = measure(camcorder_clip, sim_classes, rig);
  const auto sphere_clip = simulatedClip(sphereOptions(), 180, 12);
  const ClipStats sp = measure(sphere_clip, sim_classes, rig);
  print("rendered", r);
  print("simulated (default)", d);
  print("simulated (realistic)", s);
  print("simulated (+4:1:1 jpeg90)", c);
  print("simulated (+spheres)", sp);
  simExtraction(clipOptions(), "simulated (default)");
  const SimExtraction flat = simExtraction(realisticOptions(), "simulated (realistic)");
  simExtraction(camcorder, "simulated (+4:1:1 jpeg90)");
  const SimExtraction spheres = simExtraction(sphereOptions(), "simulated (+spheres)");
  if (const char* dir = std::getenv("MIRROR_MOCAP_WRITE_FIGURES")) writeFigures(dir, rendered[0], realistic_clip[0], r, s);

  // The render's marker blobs: a few pixels each, as the rig's optics make them.
  EXPECT_GT(median(r.areas), 4.0);
  EXPECT_LT(median(r.areas), 30.0);
  // The realistic options bring the simulator's noise on skin and on black, and its blob areas,
  // within 20 % of the render's (the default's flat Gaussian noise is the same on skin and black,
  // its blobs smaller).
  auto near = [](double a, double b) { return std::abs(std::log(a / b)) < std::log(1.2); };
  EXPECT_TRUE(near(s.skin_noise, r.skin_noise)) << s.skin_noise << " vs " << r.skin_noise;
  EXPECT_TRUE(near(s.background_noise, r.background_noise)) << s.background_noise << " vs " << r.background_noise;
  EXPECT_TRUE(near(median(s.areas), median(r.areas))) << median(s.areas) << " vs " << median(r.areas);
  EXPECT_FALSE(near(d.skin_noise, r.skin_noise) && near(median(d.areas), median(r.areas)));
  // Partly hidden spheres move the blob centroids off the projected centres, as the render's do
  // (its extraction test: 0.19-0.29 px RMS per view); whole discs keep them within 0.15 px.
  EXPECT_LT(flat.centroid_rms_px, 0.15);
  EXPECT_GT(spheres.centroid_rms_px, 0.2);
  EXPECT_LT(spheres.centroid_rms_px, 0.5);
  EXPECT_LT(median(sp.areas), median(s.areas)) << "the skin hides part of some spheres";
  // Chroma subsampling spreads the classes' colours (rim pixels take neighbours' chroma).
  for (int k = 0; k < 4; ++k) EXPECT_GT(c.colour_spread[k], s.colour_spread[k]) << "class " << k;
}

}  // namespace
