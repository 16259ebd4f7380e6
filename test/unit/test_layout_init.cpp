// core::LayoutInitialiser, AutoInitSequence and the scan registration: synthetic faces (a rigid
// cloud of markers under slow head motion, given as candidates), the simulator, and the bad input
// the issue names (too few or collinear head markers, a face that moves while "neutral", pairs that
// do not register, a scan in centimetres).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <random>
#include <string>

#include "mirror_mocap/core/layout_init.h"
#include "mirror_mocap/core/scan_registration.h"
#include "mirror_mocap/sim/face_scan.h"
#include "mirror_mocap/sim/simulator.h"

using namespace mirror_mocap;
using namespace mirror_mocap::core;

namespace {

struct SyntheticFace {
  std::vector<Eigen::Vector3d> points;  // neutral, camera frame of the first frame
  std::vector<std::uint8_t> colours;
  std::vector<bool> head;
};

// 80 markers over a cap of a 9 cm sphere 0.55 m in front of the camera; `head` of them (spread
// over the cap, or on a line when `collinear`) are the head markers, colour 3 when `head_colour`.
SyntheticFace makeFace(int head, bool collinear = false, bool head_colour = true) {
  SyntheticFace f;
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const Eigen::Vector3d centre(0.0, 0.0, 0.62);
  while (f.points.size() < 80) {
    const Eigen::Vector3d d(u(rng), u(rng), -std::abs(u(rng)) - 0.6);
    const Eigen::Vector3d p = centre + 0.09 * d.normalized();
    bool apart = true;
    for (const auto& q : f.points) apart = apart && (q - p).norm() > 0.012;
    if (!apart) continue;
    f.points.push_back(p);
    f.colours.push_back(static_cast<std::uint8_t>(f.points.size() % 3));
    f.head.push_back(false);
  }
  for (int h = 0; h < head; ++h) {
    const std::size_t i = static_cast<std::size_t>(h * 11 + 3);
    if (collinear) f.points[i] = centre + Eigen::Vector3d(-0.04 + 0.02 * h, 0.0, -0.085);
    f.head[i] = true;
    f.colours[i] = head_colour ? 3 : f.colours[i];
  }
  return f;
}

// Frame k: the head turned slowly about the face centre; facial markers displaced by `facial(k, i)`.
std::vector<std::pair<BlobFrame, CandidateFrame>> makeFrames(const SyntheticFace& f, int frames, int first,
                                                             const std::function<Eigen::Vector3d(int, std::size_t)>& facial) {
  std::vector<std::pair<BlobFrame, CandidateFrame>> out;
  for (int k = first; k < first + frames; ++k) {
    const double a = 0.12 * std::sin(2.0 * M_PI * k / 60.0), b = 0.08 * std::sin(2.0 * M_PI * k / 45.0);
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
    const Eigen::Vector3d centre(0.0, 0.0, 0.62);
    pose.translate(centre);
    pose.rotate(Eigen::AngleAxisd(a, Eigen::Vector3d::UnitY()) * Eigen::AngleAxisd(b, Eigen::Vector3d::UnitX()));
    pose.translate(-centre);
    BlobFrame blobs;
    CandidateFrame candidates;
    blobs.stamp = candidates.stamp = 1.0 + k / 30.0;
    blobs.frame = candidates.frame = static_cast<std::uint32_t>(k);
    for (std::size_t i = 0; i < f.points.size(); ++i) {
      Blob b;
      b.view = View::Frontal;
      b.colour_class = f.colours[i];
      blobs.blobs.push_back(b);
      Candidate c;
      c.position = pose * (f.points[i] + (f.head[i] ? Eigen::Vector3d::Zero() : facial(k, i)));
      c.colour_class = f.colours[i];
      c.mirrors = kMirrorLeftBit | kMirrorRightBit;
      c.frontal_blob = static_cast<std::int32_t>(i);
      candidates.candidates.push_back(c);
    }
    out.emplace_back(std::move(blobs), std::move(candidates));
  }
  return out;
}

void addFrames(LayoutInitialiser& init, const SyntheticFace& f, int frames, int first,
               const std::function<Eigen::Vector3d(int, std::size_t)>& facial) {
  for (const auto& [blobs, candidates] : makeFrames(f, frames, first, facial)) init.addFrame(blobs, candidates);
}

RigConfig anyRig() { return loadRig(MIRROR_MOCAP_SOURCE_DIR "/config/rig.yaml"); }

LayoutInitOptions options(HeadMarkerSource source) {
  LayoutInitOptions o;
  o.auto_init.frames = 60;
  o.rigidity_frames = 60;
  o.head_source = source;
  o.head_colour = 3;
  return o;
}

const auto kStill = [](int, std::size_t) -> Eigen::Vector3d { return Eigen::Vector3d::Zero(); };

// From frame `from` on, facial markers (every one, or 2 in 5: a mouth) move by up to 4 mm, each
// along a direction and with a phase of its own.
std::function<Eigen::Vector3d(int, std::size_t)> movingFrom(int from, bool all = true) {
  return [from, all](int k, std::size_t i) -> Eigen::Vector3d {
    if (k < from || (!all && i % 5 >= 2)) return Eigen::Vector3d::Zero();
    const double a = static_cast<double>(i);
    const Eigen::Vector3d direction = Eigen::Vector3d(std::sin(1.7 * a), std::cos(2.3 * a), std::sin(0.7 * a + 1.0)).normalized();
    return 0.004 * std::sin(0.3 * (k - from) + a) * direction;
  };
}

// Every head marker of the layout is one of the face's head markers.
void expectTrueHeadMarkersOnly(const SyntheticFace& f, const MarkerLayout& layout, const LayoutInitReport& report) {
  for (const MarkerSpec& s : layout.markers) {
    if (!s.head_marker) continue;
    const Eigen::Vector3d p = report.camera_from_head * s.neutral_position;
    bool is_head = false;
    for (std::size_t i = 0; i < f.points.size(); ++i) is_head = is_head || (f.head[i] && (f.points[i] - p).norm() < 1e-5);
    EXPECT_TRUE(is_head) << s.name;
  }
}

std::string errorOf(const LayoutInitialiser& init) {
  try {
    init.run();
  } catch (const InitialisationError& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(LayoutInit, LargestCliqueAndSpread) {
  // 0-1-2-3 fully joined, 3-4-5 a triangle, 6 alone.
  std::vector<std::vector<bool>> a(7, std::vector<bool>(7, false));
  auto join = [&](int i, int j) { a[i][j] = a[j][i] = true; };
  for (int i = 0; i < 4; ++i)
    for (int j = i + 1; j < 4; ++j) join(i, j);
  join(3, 4), join(4, 5), join(3, 5);
  std::vector<int> c = largestClique(a, [](const std::vector<int>&) { return true; });
  std::sort(c.begin(), c.end());
  EXPECT_EQ(c, (std::vector<int>{0, 1, 2, 3}));
  c = largestClique(a, [](const std::vector<int>& s) { return std::find(s.begin(), s.end(), 0) == s.end(); });
  EXPECT_EQ(c.size(), 3u);
  EXPECT_NEAR(spreadAcrossMainAxis({{0, 0, 0}, {0.01, 0, 0}, {0.02, 0, 0}, {0.03, 0, 0}}), 0.0, 1e-12);
  EXPECT_GT(spreadAcrossMainAxis({{0, 0, 0}, {0.02, 0, 0}, {0, 0.02, 0}, {0.02, 0.02, 0}}), 0.009);
}

TEST(LayoutInit, HeadMarkersByColourGiveEveryMarker) {
  const SyntheticFace f = makeFace(6);
  LayoutInitialiser init(anyRig(), options(HeadMarkerSource::Colour));
  addFrames(init, f, 60, 0, kStill);
  ASSERT_TRUE(init.ready());
  LayoutInitReport report;
  const MarkerLayout layout = init.run(&report);
  EXPECT_EQ(report.head_markers, 6u);
  EXPECT_EQ(layout.markers.size(), f.points.size());
  EXPECT_LT(report.head_rigidity, 1e-6);
  EXPECT_LT(report.unexplained, 0.01);
  // Every true marker at its found position (first-frame camera coordinates).
  for (std::size_t i = 0; i < f.points.size(); ++i) {
    double best = 1.0;
    for (const MarkerSpec& s : layout.markers)
      best = std::min(best, (report.camera_from_head * s.neutral_position - f.points[i]).norm());
    EXPECT_LT(best, 1e-5) << "marker " << i;  // the head pose is filtered
  }
}

TEST(LayoutInit, AutomaticHeadMarkersAreTheRigidSet) {
  const SyntheticFace f = makeFace(7, false, false);
  LayoutInitialiser init(anyRig(), options(HeadMarkerSource::Automatic));
  addFrames(init, f, 120, 0, movingFrom(60));
  ASSERT_TRUE(init.ready());
  LayoutInitReport report;
  const MarkerLayout layout = init.run(&report);
  ASSERT_EQ(report.head_markers, 7u);
  expectTrueHeadMarkersOnly(f, layout, report);
}

TEST(LayoutInit, AutomaticHeadMarkersKeepOneFollowedToAWrongCandidateNowAndThen) {
  // A head marker out of a mirror's view is followed to another candidate for a frame now and then
  // (every 7th watched frame, 3 mm off): its distances change in 14 % of the frames, yet it is
  // rigid. The face moves throughout.
  const SyntheticFace f = makeFace(7, false, false);
  auto frames = makeFrames(f, 120, 0, movingFrom(60));
  std::size_t spiked = 0;
  while (!f.head[spiked]) ++spiked;
  for (std::size_t k = 60; k < frames.size(); k += 7)
    frames[k].second.candidates[spiked].position += Eigen::Vector3d(0.003, 0.0, 0.0);
  LayoutInitialiser init(anyRig(), options(HeadMarkerSource::Automatic));
  for (const auto& [blobs, candidates] : frames) init.addFrame(blobs, candidates);
  ASSERT_TRUE(init.ready());
  LayoutInitReport report;
  const MarkerLayout layout = init.run(&report);
  EXPECT_EQ(report.head_markers, 7u);
  expectTrueHeadMarkersOnly(f, layout, report);
}

TEST(LayoutInit, AutomaticHeadMarkersAreNotPushedOutBySkinThatMovedAlongTheirPairOnly) {
  // Head markers, skin that stays rigid with them, and below the brow two markers that move 0.65 mm
  // down once the face moves: their distance changes stay within the tolerance to every rigid
  // marker but the head marker right above them, whose pairs with them are the only ones nearly
  // along their motion. Two against one, the largest rigid set by distances alone is the skin's.
  SyntheticFace f;
  const auto add = [&f](double x_mm, double y_mm, bool head) {
    const double x = 1e-3 * x_mm, y = 1e-3 * y_mm;
    f.points.emplace_back(x, y, 0.62 - std::sqrt(0.09 * 0.09 - x * x - y * y));
    f.colours.push_back(static_cast<std::uint8_t>(f.points.size() % 3));
    f.head.push_back(head);
  };
  for (const auto& [x, y] :
       std::vector<std::pair<double, double>>{{0, -55}, {-45, -45}, {45, -45}, {-65, 0}, {65, 0}, {-60, 35}, {60, 35}})
    add(x, y, true);
  const std::size_t rigid_skin = f.points.size();
  for (const auto& [x, y] : std::vector<std::pair<double, double>>{
           {-30, -20}, {-15, -20}, {15, -20}, {30, -20}, {-45, -10}, {45, -10}, {-25, -40}, {25, -40}})
    add(x, y, false);
  const std::size_t slight = f.points.size();
  add(-6, -30, false), add(6, -30, false);
  const std::size_t moving = f.points.size();
  for (double y = 0; y <= 55; y += 11) {
    for (double x = -44; x <= 44; x += 11) {
      if (x * x + y * y < 70.0 * 70.0 && (std::abs(x) < 30 || y > 10)) add(x, y, false);
    }
  }
  ASSERT_GT(f.points.size() - moving, 30u);
  const auto motion = [&](int k, std::size_t i) -> Eigen::Vector3d {
    if (k < 60 || i < slight) return Eigen::Vector3d::Zero();
    if (i < moving) return Eigen::Vector3d(0.0, 0.00065, 0.0);
    return movingFrom(60)(k, i);
  };
  // The premise: of the rigid markers, only the head marker above them sees them move too much.
  for (std::size_t a = slight; a < moving; ++a) {
    for (std::size_t b = 0; b < slight; ++b) {
      const double change = std::abs((f.points[a] + motion(100, a) - f.points[b]).norm() - (f.points[a] - f.points[b]).norm());
      EXPECT_EQ(change > 0.0005, b == 0) << "pair " << a << ", " << b << ": " << change;
    }
  }
  (void)rigid_skin;
  LayoutInitialiser init(anyRig(), options(HeadMarkerSource::Automatic));
  addFrames(init, f, 120, 0, motion);
  ASSERT_TRUE(init.ready());
  LayoutInitReport report;
  const MarkerLayout layout = init.run(&report);
  // Every head marker is found; the two markers that moved are not head markers.
  for (std::size_t i = 0; i < slight + 2; ++i) {
    bool found_as_head = false;
    for (const MarkerSpec& s : layout.markers)
      found_as_head =
          found_as_head || (s.head_marker && (report.camera_from_head * s.neutral_position - f.points[i]).norm() < 1e-5);
    EXPECT_EQ(found_as_head, i < slight) << "marker " << i;
  }
  EXPECT_LE(report.head_rigidity, 0.0005);
}

TEST(LayoutInit, AutomaticWithoutFacialMotionSaysWhatToDo) {
  LayoutInitialiser init(anyRig(), options(HeadMarkerSource::Automatic));
  addFrames(init, makeFace(7, false, false), 120, 0, kStill);
  const std::string e = errorOf(init);
  EXPECT_NE(e.find("did not move"), std::string::npos) << e;
  EXPECT_NE(e.find("--head-colour"), std::string::npos) << e;
}

TEST(LayoutInit, TooFewHeadMarkersSaysWhatToDo) {
  LayoutInitialiser init(anyRig(), options(HeadMarkerSource::Colour));
  addFrames(init, makeFace(3), 60, 0, kStill);
  const std::string e = errorOf(init);
  EXPECT_NE(e.find("only 3 head-marker candidates"), std::string::npos) << e;
}

TEST(LayoutInit, CollinearHeadMarkersAreRefused) {
  LayoutInitialiser init(anyRig(), options(HeadMarkerSource::Colour));
  addFrames(init, makeFace(5, true), 60, 0, kStill);
  const std::string e = errorOf(init);
  EXPECT_NE(e.find("on a line"), std::string::npos) << e;
}

TEST(LayoutInit, AFaceThatMovesWhileNeutralIsRefused) {
  LayoutInitialiser init(anyRig(), options(HeadMarkerSource::Colour));
  addFrames(init, makeFace(6), 60, 0, movingFrom(0, false));
  const std::string e = errorOf(init);
  EXPECT_NE(e.find("the face moved during the neutral frames"), std::string::npos) << e;
  // Accepted on request, with a warning.
  LayoutInitOptions o = options(HeadMarkerSource::Colour);
  o.accept_motion = true;
  LayoutInitialiser lenient(anyRig(), o);
  addFrames(lenient, makeFace(6), 60, 0, movingFrom(0, false));
  LayoutInitReport report;
  EXPECT_NO_THROW(lenient.run(&report));
  EXPECT_EQ(report.warnings.size(), 1u);
}

TEST(LayoutInit, PixelsThatNameNoMarkerAreRefused) {
  LayoutInitOptions o = options(HeadMarkerSource::Pixels);
  o.head_pixels = {{1.0, 1.0}};
  LayoutInitialiser init(anyRig(), o);
  addFrames(init, makeFace(6), 60, 0, kStill);
  const std::string e = errorOf(init);
  EXPECT_NE(e.find("no marker found in the first frame within"), std::string::npos) << e;
}

TEST(AutoInitSequence, FailsOnEmptyFramesAndStartsOver) {
  AutoInitParams p;
  p.frames = 3;
  AutoInitSequence seq(p, MarkerLayout());
  CandidateFrame empty;
  EXPECT_EQ(seq.addFrame(empty), AutoInitSequence::Step::Collecting);
  seq.addFrame(empty);
  EXPECT_EQ(seq.addFrame(empty), AutoInitSequence::Step::Failed);
  EXPECT_FALSE(seq.error().empty());
  EXPECT_EQ(seq.frames(), 0u);
  EXPECT_EQ(seq.addFrame(empty), AutoInitSequence::Step::Collecting);
}

TEST(LayoutInitSequence, ReportsProgressAndAFailedAttemptStartsOver) {
  // The live graph's sequencing: a still face first (head markers cannot be told), then one whose
  // face moves after the neutral frames.
  const SyntheticFace f = makeFace(7, false, false);
  LayoutInitSequence seq(anyRig(), options(HeadMarkerSource::Automatic));
  EXPECT_EQ(seq.framesNeeded(), 120u);
  const auto still = makeFrames(f, 120, 0, kStill);
  LayoutInitSequence::Step step = LayoutInitSequence::Step::Collecting;
  for (std::size_t k = 0; k < still.size(); ++k) {
    step = seq.addFrame(still[k].first, still[k].second);
    if (k == 9) {
      EXPECT_EQ(seq.progress(), "neutral frames: 10 of 60");
    }
    if (k == 69) {
      EXPECT_EQ(seq.progress(), "frames watched for the rigid head markers: 10 of 60");
    }
    if (k + 1 < still.size()) {
      EXPECT_EQ(step, LayoutInitSequence::Step::Collecting) << k;
    }
  }
  ASSERT_EQ(step, LayoutInitSequence::Step::Failed);
  EXPECT_NE(seq.error().find("did not move"), std::string::npos) << seq.error();
  EXPECT_EQ(seq.attempts(), 1u);
  EXPECT_EQ(seq.frames(), 0u);
  for (const auto& [blobs, candidates] : makeFrames(f, 120, 120, movingFrom(180))) step = seq.addFrame(blobs, candidates);
  ASSERT_EQ(step, LayoutInitSequence::Step::Done) << seq.error();
  EXPECT_EQ(seq.attempts(), 2u);
  EXPECT_EQ(seq.report().head_markers, 7u);
  EXPECT_EQ(seq.layout().headMarkerIndices().size(), 7u);
  EXPECT_DOUBLE_EQ(seq.firstStamp(), 1.0 + 120 / 30.0);
  // Once done it stays done.
  EXPECT_EQ(seq.addFrame(still[0].first, still[0].second), LayoutInitSequence::Step::Done);
}

TEST(LayoutInit, HeadColourOfTheColoursFile) {
  const std::string path = ::testing::TempDir() + "/head_colour_colours.yaml";
  std::ofstream(path)
      << "head_colour: 1\nclasses:\n  - name: a\n    samples: [[1.0, 0.0, 0.0]]\n  - name: b\n    samples: [[0.0, 1.0, 0.0]]\n";
  EXPECT_EQ(loadHeadColour(path), 1);
  EXPECT_EQ(loadColourClasses(path).size(), 2u);
  LayoutInitOptions o;
  EXPECT_TRUE(useHeadColourOf(path, o));
  EXPECT_EQ(o.head_source, HeadMarkerSource::Colour);
  EXPECT_EQ(o.head_colour, 1);
  LayoutInitOptions unchanged;
  EXPECT_FALSE(useHeadColourOf(MIRROR_MOCAP_SOURCE_DIR "/config/colours.yaml", unchanged));
  EXPECT_EQ(unchanged.head_source, HeadMarkerSource::Automatic);
  std::ofstream(path) << "head_colour: 2\nclasses:\n  - name: a\n    samples: [[1.0, 0.0, 0.0]]\n";
  EXPECT_THROW(loadHeadColour(path), std::runtime_error);
  EXPECT_EQ(loadHeadColour(MIRROR_MOCAP_SOURCE_DIR "/config/colours.yaml"), -1);
  std::remove(path.c_str());
}

TEST(ScanRegistration, UnitsOtherThanMetresAreNamed) {
  ScanMesh scan;
  scan.vertices = {{0, 0, 0}, {0.16, 0.0, 0.0}, {0.0, 0.2, 0.1}};
  EXPECT_NO_THROW(checkScanUnits(scan, "m.obj"));
  for (auto& v : scan.vertices) v *= 100.0;
  try {
    checkScanUnits(scan, "cm.obj");
    FAIL() << "a scan in centimetres passed";
  } catch (const InitialisationError& e) {
    EXPECT_NE(std::string(e.what()).find("centimetres; scale it by 0.01"), std::string::npos) << e.what();
  }
  for (auto& v : scan.vertices) v *= 10.0;
  EXPECT_THROW(checkScanUnits(scan, "mm.obj"), InitialisationError);
}

TEST(ScanRegistration, SimulatedScanGivesTheFirstFrameCorrespondences) {
  const RigConfig rig = anyRig();
  sim::SimOptions so;
  so.seed = 4;
  const sim::Simulator simulator(rig, so);
  sim::FaceScanOptions scan_options;
  scan_options.noise_sigma = 0.001;
  const sim::FaceScan scan = sim::makeFaceScan(simulator, scan_options);
  const BlobFrame blobs = simulator.truthBlobs(simulator.truth(0));
  CandidateTriangulator triangulator(rig);
  CandidateFrame candidates;
  triangulator.triangulate(blobs, candidates);
  const ScanResult result = markersFromScan(scan.mesh, scan.pairs, rig, blobs, candidates);
  EXPECT_LT(result.registration_rms, 0.001);
  std::size_t right = 0;
  for (const auto& b : result.blobs) {
    const int id = blobs.blobs[b[0]].marker_id;
    right += (b[1] < 0 || blobs.blobs[b[1]].marker_id == id) && (b[2] < 0 || blobs.blobs[b[2]].marker_id == id);
  }
  ASSERT_GT(result.blobs.size(), 200u);
  EXPECT_GE(static_cast<double>(right), 0.99 * result.blobs.size());
  // Every head marker seen directly and in a mirror is among them, though head markers sit at the
  // scan's edge, where a frontal ray can pass just beside the noisy mesh.
  int head_markers = 0;
  for (const MarkerSpec& s : simulator.layout().markers) {
    if (!s.head_marker) continue;
    bool frontal = false, mirror = false, found = false;
    for (const Blob& b : blobs.blobs) {
      if (b.marker_id != static_cast<std::int32_t>(s.id)) continue;
      frontal = frontal || b.view == View::Frontal;
      mirror = mirror || b.view != View::Frontal;
    }
    if (!frontal || !mirror) continue;
    ++head_markers;
    for (const auto& b : result.blobs) found = found || blobs.blobs[b[0]].marker_id == static_cast<std::int32_t>(s.id);
    EXPECT_TRUE(found) << "head marker " << s.name;
  }
  EXPECT_GE(head_markers, 6);

  // The same pairs in the wrong order do not register.
  std::vector<ScanPair> shuffled = scan.pairs;
  std::swap(shuffled[0].point, shuffled[3].point);
  try {
    markersFromScan(scan.mesh, shuffled, rig, blobs, candidates);
    FAIL() << "pairs in the wrong order registered";
  } catch (const InitialisationError& e) {
    EXPECT_NE(std::string(e.what()).find("the pairs do not register"), std::string::npos) << e.what();
  }
}

TEST(SimulatorInitialisation, HeadColourAndNeutralStart) {
  const RigConfig rig = anyRig();
  sim::SimOptions so;
  so.seed = 5;
  so.head_colour = 2;
  so.neutral_start_s = 2.0;
  const sim::Simulator simulator(rig, so);
  for (const MarkerSpec& s : simulator.layout().markers) EXPECT_EQ(s.colour_class == 2, s.head_marker) << s.name;
  // During the neutral start the face is rigid: head-frame positions are the layout's.
  double worst = 0.0, turned = 0.0;
  for (std::uint32_t k = 0; k < 60; k += 7) {
    const sim::FrameTruth t = simulator.truth(k);
    turned = std::max(turned, rotationAngleBetween(t.head_pose.linear(), simulator.neutralHeadPose().linear()));
    for (std::size_t i = 0; i < t.positions.size(); ++i) {
      worst = std::max(worst, (t.head_pose.inverse() * t.positions[i] - simulator.layout().markers[i].neutral_position).norm());
    }
  }
  EXPECT_LT(worst, 1e-9);
  EXPECT_GT(turned, 0.1);  // the head moves
}
