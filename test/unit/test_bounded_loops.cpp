// Loops whose trip count comes from coordinates or radii stay bounded whatever the input: huge,
// infinite and NaN positions and radii reach the candidate grid, head-pose acquisition and local
// search, the tracker's gates, triangulation's bands and depth gate, and extraction's merge reach
// and split windows. Each call runs under a deadline, so that a hang fails instead of stalling the
// suite. And a layout with such a position is rejected when it is validated.
#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include <chrono>
#include <cmath>
#include <fstream>
#include <future>
#include <limits>
#include <random>
#include <memory>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "mirror_mocap/core/candidate_grid.h"
#include "mirror_mocap/core/colour_classes.h"
#include "mirror_mocap/core/extraction.h"
#include "mirror_mocap/core/head_pose.h"
#include "mirror_mocap/core/marker_layout.h"
#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/core/tracker.h"
#include "mirror_mocap/core/triangulation.h"
#include "test_head_pose_scene.h"

using namespace mirror_mocap::core;

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kHuge = std::numeric_limits<double>::max();  // 1.8e308, what a parser makes of some text
const std::string kRig = std::string(MIRROR_MOCAP_SOURCE_DIR) + "/config/rig.yaml";
const std::string kColours = std::string(MIRROR_MOCAP_SOURCE_DIR) + "/config/colours.yaml";

// Runs fn on another thread; fails (and leaves the thread behind: a hung loop cannot be stopped)
// when it does not return within the deadline.
template <typename Fn>
void expectPrompt(Fn fn, const std::string& what, double seconds = 10.0) {
  // A detached thread, not std::async's future: that future's destructor would wait for a hung call.
  auto done = std::make_shared<std::promise<void>>();
  std::future<void> finished = done->get_future();
  std::thread([fn, done]() mutable {
    try {
      fn();
      done->set_value();
    } catch (...) {
      done->set_exception(std::current_exception());
    }
  }).detach();
  if (finished.wait_for(std::chrono::duration<double>(seconds)) != std::future_status::ready) {
    ADD_FAILURE() << what << ": did not return within " << seconds << " s";
    return;
  }
  try {
    finished.get();
  } catch (const std::exception& e) {
    // Rejecting a hostile input is fine; hanging is not.
    std::printf("[bounded loops] %s: rejected: %s\n", what.c_str(), e.what());
  }
}

const std::vector<double> kHostile = {1e18, -1e18, kHuge, -kHuge, kInf, -kInf, kNaN, 1e300, 4.7e15};

Candidate candidateAt(const Eigen::Vector3d& p, std::uint8_t colour) {
  Candidate c;
  c.position = p;
  c.colour_class = colour;
  c.mirrors = kMirrorLeftBit | kMirrorRightBit;
  return c;
}

}  // namespace

TEST(BoundedLoops, CandidateGridQueriesReturnPromptlyAndStayCorrect) {
  CandidateFrame frame;
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-0.1, 0.1);
  for (int i = 0; i < 200; ++i) frame.candidates.push_back(candidateAt({u(rng), u(rng), 0.5 + u(rng)}, i % 4));
  for (double v : kHostile) {
    frame.candidates.push_back(candidateAt({v, 0.0, 0.5}, 0));
    frame.candidates.push_back(candidateAt({0.0, v, v}, 1));
  }
  CandidateGrid grid;
  grid.build(frame, 0.02);
  std::vector<double> radii = {0.01, 1.0, 1e10, 1e300, kInf, kNaN, -1.0};
  for (double v : kHostile) {
    for (double r : radii) {
      for (const Eigen::Vector3d& p : {Eigen::Vector3d(v, 0.0, 0.5), Eigen::Vector3d(0.0, v, v), Eigen::Vector3d(v, v, v)}) {
        expectPrompt(
            [&grid, p, r] {
              long visits = 0;
              for (std::uint8_t colour = 0; colour < 4; ++colour)
                grid.forEachNear(p, r, colour, [&](std::uint32_t) { ++visits; });
            },
            "grid query at " + std::to_string(v) + " radius " + std::to_string(r), 5.0);
      }
    }
  }
  // A radius covering everything visits every finite candidate of the colour exactly once.
  for (double r : {1e300, kInf}) {
    std::multiset<std::uint32_t> seen;
    grid.forEachNear(Eigen::Vector3d(0.0, 0.0, 0.5), r, 0, [&](std::uint32_t c) { seen.insert(c); });
    std::size_t expected = 0;
    for (std::size_t c = 0; c < frame.candidates.size(); ++c) {
      const Candidate& cand = frame.candidates[c];
      if (cand.colour_class != 0 || !cand.position.allFinite()) continue;
      ++expected;
      EXPECT_EQ(seen.count(static_cast<std::uint32_t>(c)), 1u) << "candidate " << c << " radius " << r;
    }
    EXPECT_EQ(seen.size(), expected) << "radius " << r;
  }
  // A far but finite candidate is still found from next to it.
  std::vector<std::uint32_t> near_far;
  grid.forEachNear(Eigen::Vector3d(1e18, 0.0, 0.5), 0.01, 0, [&](std::uint32_t c) { near_far.push_back(c); });
  ASSERT_FALSE(near_far.empty());
  EXPECT_EQ(frame.candidates[near_far.front()].position.x(), 1e18);
  // A NaN query point visits nothing.
  int visits = 0;
  grid.forEachNear(Eigen::Vector3d(kNaN, 0.0, 0.5), 1.0, 0, [&](std::uint32_t) { ++visits; });
  EXPECT_EQ(visits, 0);
}

TEST(BoundedLoops, HeadPoseWithAFarHeadMarkerReturnsPromptly) {
  // The layouts validateLayout rejects, built in code and given to the estimator directly.
  for (double v : {kHuge, 1e18, -1e18, 1e300}) {
    MarkerLayout layout = head_pose_scene::makeLayout(20);
    layout.markers[2].neutral_position.x() = v;
    std::mt19937 rng(2);
    const MarkerLayout truth_layout = head_pose_scene::makeLayout(20);
    expectPrompt(
        [layout, truth_layout, rng]() mutable {
          HeadPoseEstimator est(layout);
          for (std::uint32_t f = 0; f < 4; ++f) {
            const head_pose_scene::SceneFrame s = head_pose_scene::makeFrame(truth_layout, f, f / 29.97, {}, rng);
            est.process(s.candidates);
          }
        },
        "head pose, head marker x = " + std::to_string(v));
  }
}

TEST(BoundedLoops, HeadPoseWithHostileCandidatesReturnsPromptly) {
  const MarkerLayout layout = head_pose_scene::makeLayout(20);
  for (double v : kHostile) {
    std::mt19937 rng(3);
    expectPrompt(
        [layout, rng, v]() mutable {
          HeadPoseEstimator est(layout);
          for (std::uint32_t f = 0; f < 6; ++f) {
            head_pose_scene::SceneFrame s = head_pose_scene::makeFrame(layout, f, f / 29.97, {}, rng);
            // From frame 3 on (tracking: local search) the head markers' candidates go far away.
            if (f >= 3) {
              for (std::size_t h = 0; h < 7; ++h) {
                const int c = s.candidate_of_marker[h];
                if (c >= 0) s.candidates.candidates[static_cast<std::size_t>(c)].position = Eigen::Vector3d(v, v, 0.5);
              }
            }
            for (int k = 0; k < 5; ++k)
              s.candidates.candidates.push_back(candidateAt({v, -v, v}, static_cast<std::uint8_t>(k % 4)));
            est.process(s.candidates);
          }
        },
        "head pose, candidates at " + std::to_string(v));
  }
}

TEST(BoundedLoops, TrackerWithHostileCandidatesReturnsPromptly) {
  const MarkerLayout layout = head_pose_scene::makeLayout(60);
  for (double v : kHostile) {
    expectPrompt(
        [layout, v] {
          MarkerTracker tracker(layout, TrackerParams());
          for (std::uint32_t f = 0; f < 5; ++f) {
            CandidateFrame cf;
            cf.stamp = 1.0 + f / 29.97;
            cf.frame = f;
            for (std::size_t i = 0; i < layout.markers.size(); ++i) {
              Eigen::Vector3d p = layout.markers[i].neutral_position;
              if (f >= 2 && i % 3 == 0) p = Eigen::Vector3d(v, p.y(), v);  // tracked markers sent far away
              Candidate c = candidateAt(p, layout.markers[i].colour_class);
              c.frontal_blob = static_cast<std::int32_t>(i);
              cf.candidates.push_back(c);
            }
            tracker.process(cf);
          }
        },
        "tracker, candidates at " + std::to_string(v));
  }
}

TEST(BoundedLoops, TriangulationWithHostileBlobsReturnsPromptly) {
  const RigConfig rig = loadRig(kRig);
  for (double v : kHostile) {
    expectPrompt(
        [rig, v] {
          CandidateTriangulator t(rig);
          // A depth prior with far points too, then frames whose blobs lie far outside the image.
          t.setDepthPrior({Eigen::Vector3d(0.0, 0.0, 0.55), Eigen::Vector3d(v, v, v), Eigen::Vector3d(0.01, v, 0.5)}, 1.0);
          for (int f = 0; f < 3; ++f) {
            BlobFrame frame;
            frame.stamp = 1.0 + (f + 1) / 29.97;
            frame.frame = static_cast<std::uint32_t>(f);
            for (View view : {View::Frontal, View::LeftMirror, View::RightMirror}) {
              for (int k = 0; k < 4; ++k) {
                Blob b;
                b.view = view;
                b.colour_class = static_cast<std::uint8_t>(k);
                b.x = k % 2 ? v : 100.0 + 50.0 * k;
                b.y = k % 2 ? 240.0 : v;
                frame.blobs.push_back(b);
              }
              Blob ok;
              ok.view = view;
              ok.x = view == View::Frontal ? 360.0 : view == View::LeftMirror ? 100.0 : 620.0;
              ok.y = 240.0;
              frame.blobs.push_back(ok);
            }
            CandidateFrame out;
            t.triangulate(frame, out);
          }
        },
        "triangulation, blobs at " + std::to_string(v));
  }
}

TEST(BoundedLoops, ExtractionWithHugeDistancesReturnsPromptly) {
  const RigConfig rig = loadRig(kRig);
  const std::vector<ColourClass> classes = loadColourClasses(kColours);
  cv::Mat image(rig.camera.height(), rig.camera.width(), CV_8UC3, cv::Scalar(0, 0, 0));
  // Bright discs of the first class's colour, some touching (split candidates).
  const cv::Scalar colour(255, 255, 255);
  for (int k = 0; k < 12; ++k) cv::circle(image, cv::Point(230 + 20 * k, 200 + (k % 3) * 7), 4, colour, -1);
  for (double d : {1e300, 1e18, 2.0e9}) {
    ExtractionParams params;
    params.merge_distance = d;
    params.split_distance = d;
    expectPrompt(
        [classes, rig, params, image] {
          MarkerExtractor extractor(classes, rig, params);
          BlobFrame frame;
          extractor.extract(image, PixelFormat::Bgr8, frame);
        },
        "extraction, merge and split distance " + std::to_string(d));
  }
}

TEST(BoundedLoops, ValidateLayoutRejectsFarPositionsNamingMarkerKeyAndValue) {
  for (double v : {kHuge, 1e18, -1e18, 1.5, -1.01}) {
    MarkerLayout layout = head_pose_scene::makeLayout(5);
    layout.markers[3].neutral_position.y() = v;
    try {
      validateLayout(layout, 254, true, "far.yaml");
      ADD_FAILURE() << "accepted a marker at y = " << v;
    } catch (const std::runtime_error& e) {
      const std::string what = e.what();
      EXPECT_NE(what.find("far.yaml"), std::string::npos) << what;
      EXPECT_NE(what.find(layout.markers[3].name), std::string::npos) << what;
      EXPECT_NE(what.find("position"), std::string::npos) << what;
      std::ostringstream value;
      value.precision(17);
      value << v;
      EXPECT_NE(what.find(value.str()), std::string::npos) << what << " (value " << value.str() << ")";
    }
  }
  // Within the bound: accepted.
  MarkerLayout layout = head_pose_scene::makeLayout(5);
  layout.markers[3].neutral_position = Eigen::Vector3d(0.0, 0.0, -0.99);
  EXPECT_NO_THROW(validateLayout(layout, 254, true, "near.yaml"));
  // Through the file reader as well.
  const std::string path = ::testing::TempDir() + "/mirror_mocap_far_layout.yaml";
  layout.markers[3].neutral_position = Eigen::Vector3d(1e18, 0.0, 0.0);
  saveLayout(layout, path);
  EXPECT_THROW(loadLayout(path, 254, true), std::runtime_error);
}
