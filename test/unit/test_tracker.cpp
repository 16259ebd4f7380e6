// Marker tracking (paper §5.2-5.3) against ground truth: the neighbour model's validity test and
// estimates, the tracker's association, false-tracking detection, conflicts, gap filling and reset,
// and whole clips with identity, error and the rectification-off baseline.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <stdexcept>

#include "mirror_mocap/core/marker_layout.h"
#include "mirror_mocap/core/neighbour_model.h"
#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/core/tracker.h"
#include "test_tracker_clip.h"

using namespace mirror_mocap::core;
using namespace tracker_clip;

namespace {
const std::string kRig = std::string(MIRROR_MOCAP_SOURCE_DIR) + "/config/rig.yaml";

void print(const char* what, const ClipReport& r) {
  std::printf(
      "[%s] frames %zu markers %zu: candidates/marker %.2f ghosts/marker %.2f | swaps %zu missing %zu | "
      "tracked RMS %.3f mm (%zu) estimated RMS %.3f mm (%zu, max %.2f mm) | false tracking %.2f %% conflicts %.2f %% "
      "estimated %.2f %% per frame | derailed at 10/50/100 %%: %.1f / %.1f / %.1f %% | %.3f ms/frame\n",
      what, r.frames, r.markers, r.candidates_per_marker, r.ghosts_per_marker, r.identity_swaps, r.missing_outputs,
      r.tracked_rms * 1e3, r.tracked, r.estimated_rms * 1e3, r.estimated, r.max_estimated_error * 1e3,
      100 * r.false_tracking_rate, 100 * r.conflict_rate, 100 * r.estimated_rate, 100 * derailedAt(r, 0.1),
      100 * derailedAt(r, 0.5), 100 * derailedAt(r, 1.0), 1e3 * r.seconds / std::max<std::size_t>(1, r.frames));
  for (std::size_t k = 0; k < r.swaps.size() && k < 10; ++k) {
    const auto& e = r.swaps[k];
    std::printf("  swap: frame %u marker %zu (closer to %zu) status %d error %.2f mm\n", e.frame, e.marker, e.other, e.status,
                e.error * 1e3);
  }
}

// Three head markers along x, below the test faces; `id` is the next free id.
void addHeadMarkers(MarkerLayout& layout, std::uint32_t& id) {
  for (int h = 0; h < 3; ++h) {
    MarkerSpec s;
    s.id = id++;
    s.name = "head" + std::to_string(h);
    s.head_marker = true;
    s.neutral_position = Eigen::Vector3d(-0.08 + 0.08 * h, -0.08, -0.02);
    layout.markers.push_back(s);
  }
}

// A flat 7x7 grid of facial markers 8 mm apart (one colour) plus three head markers.
MarkerLayout gridLayout(int colours = 1) {
  MarkerLayout layout;
  std::uint32_t id = 0;
  addHeadMarkers(layout, id);
  for (int r = 0; r < 7; ++r) {
    for (int c = 0; c < 7; ++c) {
      MarkerSpec s;
      s.id = id++;
      s.name = "m" + std::to_string(r) + "_" + std::to_string(c);
      s.colour_class = static_cast<std::uint8_t>((r * 7 + c) % colours);
      s.neutral_position = Eigen::Vector3d(0.008 * (c - 3), 0.008 * (r - 3), -0.05);
      layout.markers.push_back(s);
    }
  }
  return layout;
}

// gridLayout()'s middle marker (row 3, column 3, after the three head markers).
constexpr std::size_t kGridCentre = 3 + 3 * 7 + 3;

// One candidate per marker at `positions` (blob indices = marker index in every view).
CandidateFrame perfectCandidates(const MarkerLayout& layout, const std::vector<Eigen::Vector3d>& positions, double stamp,
                                 const std::vector<int>& skip = {}) {
  CandidateFrame f;
  f.stamp = stamp;
  for (std::size_t i = 0; i < layout.markers.size(); ++i) {
    if (std::find(skip.begin(), skip.end(), static_cast<int>(i)) != skip.end()) continue;
    Candidate c;
    c.position = positions[i];
    c.colour_class = layout.markers[i].colour_class;
    c.frontal_blob = static_cast<int>(i);
    c.left_blob = static_cast<int>(i);
    c.mirrors = kMirrorLeftBit;
    f.candidates.push_back(c);
  }
  return f;
}

std::vector<Eigen::Vector3d> neutral(const MarkerLayout& layout, const Eigen::Vector3d& facial_shift = Eigen::Vector3d::Zero()) {
  std::vector<Eigen::Vector3d> p;
  for (const MarkerSpec& s : layout.markers)
    p.push_back(s.neutral_position + (s.head_marker ? Eigen::Vector3d::Zero() : facial_shift));
  return p;
}

constexpr double kFrame = 1.0 / 30.0;

// Gives every candidate of `frame` rays that meet (residual 0.01 mm) and adds a crossed pairing at
// `position`: frontal blob `frontal_blob` with left blob `left_blob`, whose rays miss by 0.15 mm.
void addCrossedPairing(CandidateFrame& frame, const Eigen::Vector3d& position, int frontal_blob, int left_blob) {
  for (Candidate& c : frame.candidates) c.residual = 0.00001;
  Candidate crossed;
  crossed.position = position;
  crossed.frontal_blob = frontal_blob;
  crossed.left_blob = left_blob;
  crossed.mirrors = kMirrorLeftBit;
  crossed.residual = 0.00015;
  frame.candidates.push_back(crossed);
}
}  // namespace

// ---- Neighbour model ---------------------------------------------------------------------------
TEST(TrackerNeighbourModel, NeighboursAreFacialMarkersWithinRadiusNearestFirst) {
  const MarkerLayout layout = gridLayout();
  NeighbourParams p;
  p.radius = 0.0115;  // the 8 around a grid point: 8 mm and 11.3 mm
  const NeighbourModel model(layout, p);
  const std::size_t centre = kGridCentre;
  ASSERT_EQ(model.neighbours(centre).size(), 8u);
  EXPECT_NEAR(model.neighbours(centre).front().distance, 0.008, 1e-12);
  EXPECT_NEAR(model.neighbours(centre).back().distance, 0.008 * std::sqrt(2.0), 1e-12);
  EXPECT_NEAR(model.neighbours(centre).front().weight, 1.0 / (0.008 + p.kc), 1e-9);
  EXPECT_EQ(model.neighbours(3).size(), 4u);  // a corner: its 3 within ε and the next nearest
  EXPECT_TRUE(model.neighbours(0).empty());   // head markers have none
  for (const Neighbour& nb : model.neighbours(centre)) EXPECT_FALSE(layout.markers[nb.index].head_marker);
}

TEST(TrackerNeighbourModel, JudgementSeparatesCoherentFromOutlyingMotion) {
  const MarkerLayout layout = gridLayout();
  NeighbourParams p;
  p.radius = 0.02;
  const NeighbourModel model(layout, p);
  const std::size_t centre = kGridCentre;
  std::vector<Eigen::Vector3d> motions(layout.markers.size(), Eigen::Vector3d(0.0, 0.004, 0.0));
  std::vector<std::uint8_t> usable(layout.markers.size(), 1);
  // A third of the neighbours moved the other way (a lip edge, or their own false tracking):
  // Ω keeps the most similar 2/3, so a coherent motion is still valid.
  for (std::size_t b = 0; b < model.neighbours(centre).size(); b += 3)
    motions[model.neighbours(centre)[b].index] = Eigen::Vector3d(0.0, -0.006, 0.0);
  const double coherent = model.judge(centre, Eigen::Vector3d(0.0002, 0.0041, 0.0), motions, usable);
  const double outlier = model.judge(centre, Eigen::Vector3d(0.006, 0.004, 0.0), motions, usable);
  EXPECT_GE(coherent, 0.0);
  EXPECT_LT(coherent, 0.5);
  EXPECT_GT(outlier, 8.0);
  // Eq. 8 by hand for all-equal neighbours: σ = 0, S = (v - μ) / k.
  std::fill(motions.begin(), motions.end(), Eigen::Vector3d(0.001, 0.0, 0.0));
  EXPECT_NEAR(model.judge(centre, Eigen::Vector3d(0.001, 0.0018, 0.0), motions, usable), 0.0018 / p.k, 1e-6);
  // Fewer than two usable neighbours: no judgement.
  std::fill(usable.begin(), usable.end(), 0);
  usable[model.neighbours(centre)[0].index] = 1;
  EXPECT_LT(model.judge(centre, Eigen::Vector3d::Zero(), motions, usable), 0.0);
}

// Ω is the α most similar of the nearest `jf_neighbours` usable neighbours, the earlier slot first
// on a tie, for every count of usable neighbours (odd and even, which the paired comparisons treat
// apart), with many ties (motions drawn from a few values, as where a region has not moved yet),
// and with caps below, near and above the number of usable neighbours.
TEST(TrackerNeighbourModel, OmegaIsTheMostSimilarNeighboursEarlierSlotsFirstOnTies) {
  const MarkerLayout layout = gridLayout();
  // One model per cap: the cap leaves the neighbourhoods as they are.
  std::vector<NeighbourModel> models;
  for (const int cap : {2, 5, 9, 32}) {
    NeighbourParams p;
    p.radius = 0.02;
    p.jf_neighbours = cap;
    models.emplace_back(layout, p);
  }
  const std::size_t centre = kGridCentre;
  const std::vector<Neighbour>& list = models.front().neighbours(centre);
  ASSERT_GE(list.size(), 12u);
  std::mt19937 rng(7);
  int tied_cases = 0, capped_cases = 0;
  for (int trial = 0; trial < 4000; ++trial) {
    const NeighbourModel& model = models[static_cast<std::size_t>((trial / 4) % 4)];  // each with every level count
    const int cap = model.params().jf_neighbours;
    std::vector<Eigen::Vector3d> motions(layout.markers.size(), Eigen::Vector3d::Zero());
    std::vector<std::uint8_t> usable(layout.markers.size(), 0);
    const int levels = 1 + trial % 4;  // 1: every motion equal
    for (Eigen::Vector3d& m : motions) m = Eigen::Vector3d(0.001 * (rng() % levels), 0.0, 0.0);
    for (const Neighbour& nb : list) usable[nb.index] = rng() % 4 != 0;
    const Eigen::Vector3d v(0.0005, 0.0, 0.0);
    // By hand: the first jf_neighbours usable slots (the list is nearest first) ordered by
    // (distance to v, slot), the first round(α n) kept.
    std::vector<std::pair<double, int>> order;
    int usable_count = 0;
    for (std::size_t b = 0; b < list.size(); ++b) {
      if (!usable[list[b].index]) continue;
      ++usable_count;
      if (static_cast<int>(order.size()) < cap) {
        order.emplace_back((motions[list[b].index] - v).squaredNorm(), static_cast<int>(b));
      }
    }
    capped_cases += usable_count > cap;
    std::uint32_t omega = 0;
    const double jf = model.judge(centre, v, motions, usable, &omega);
    if (order.size() < 2) {
      EXPECT_LT(jf, 0.0);
      continue;
    }
    std::sort(order.begin(), order.end());
    const int n = static_cast<int>(order.size());
    const int kept = std::min(n, std::max(2, static_cast<int>(model.params().alpha * n + 0.5)));
    std::uint32_t expected = 0;
    for (int k = 0; k < kept; ++k) expected |= 1u << order[k].second;
    tied_cases += kept < n && order[kept - 1].first == order[kept].first;
    ASSERT_EQ(omega, expected) << "trial " << trial << ", " << n << " usable neighbours judged, cap " << cap;
  }
  EXPECT_GT(tied_cases, 500);     // the ties at Ω's edge were exercised
  EXPECT_GT(capped_cases, 1500);  // and the cap, where it binds
}

// The cap changes the judgement only through the neighbours it leaves out: a farther usable
// neighbour moving exactly as the judged marker does not enter Ω, a nearer one does (and moves JF).
TEST(TrackerNeighbourModel, JudgementReadsOnlyTheNearestUsableNeighbours) {
  const MarkerLayout layout = gridLayout();
  NeighbourParams p;
  p.radius = 0.02;
  p.jf_neighbours = 6;
  const NeighbourModel model(layout, p);
  const std::size_t centre = kGridCentre;
  const std::vector<Neighbour>& list = model.neighbours(centre);
  ASSERT_GE(list.size(), 12u);
  std::vector<Eigen::Vector3d> motions(layout.markers.size(), Eigen::Vector3d(0.0, 0.004, 0.0));
  std::vector<std::uint8_t> usable(layout.markers.size(), 1);
  usable[list[1].index] = 0;  // slots 0, 2..6 are the six judged
  for (std::size_t b = 0; b < list.size(); ++b) motions[list[b].index].x() = 0.0001 * static_cast<double>(b);
  const Eigen::Vector3d v(0.0002, 0.0041, 0.0);
  const double jf = model.judge(centre, v, motions, usable);
  ASSERT_GE(jf, 0.0);
  std::vector<Eigen::Vector3d> far_moved = motions;
  for (std::size_t b = 7; b < list.size(); ++b) far_moved[list[b].index] = v;
  EXPECT_EQ(model.judge(centre, v, far_moved, usable), jf);
  std::vector<Eigen::Vector3d> near_moved = motions;
  near_moved[list[6].index] = v;
  EXPECT_NE(model.judge(centre, v, near_moved, usable), jf);
  // The unusable slot 1 is skipped, not counted: moving it changes nothing either.
  far_moved[list[1].index] = v;
  EXPECT_EQ(model.judge(centre, v, far_moved, usable), jf);
}

TEST(TrackerNeighbourModel, InverseDistanceAndRbfEstimates) {
  const MarkerLayout layout = gridLayout();
  NeighbourParams p;
  p.radius = 0.0115;
  const NeighbourModel model(layout, p);
  const std::size_t centre = kGridCentre;
  std::vector<Eigen::Vector3d> motions(layout.markers.size(), Eigen::Vector3d::Zero());
  std::vector<std::uint8_t> source(layout.markers.size(), 0);
  // Two sources: eq. 9 normalised by hand.
  const Neighbour a = model.neighbours(centre)[0], b = model.neighbours(centre).back();
  motions[a.index] = Eigen::Vector3d(0.002, 0.0, 0.0);
  motions[b.index] = Eigen::Vector3d(0.0, 0.004, 0.0);
  source[a.index] = source[b.index] = 1;
  Eigen::Vector3d v;
  double support = 0.0;
  ASSERT_TRUE(model.estimate(centre, EstimationMethod::InverseDistance, motions, source, 0u, &v, &support));
  const Eigen::Vector3d expected = (a.weight * motions[a.index] + b.weight * motions[b.index]) / (a.weight + b.weight);
  EXPECT_LT((v - expected).norm(), 1e-12);
  EXPECT_GT(support, 0.1);
  EXPECT_LT(support, 0.5);
  // Preferred neighbours (bit 0 only) win when they are sources.
  ASSERT_TRUE(model.estimate(centre, EstimationMethod::InverseDistance, motions, source, 1u, &v, &support));
  EXPECT_LT((v - motions[a.index]).norm(), 1e-12);
  // No source: no estimate.
  std::fill(source.begin(), source.end(), 0);
  EXPECT_FALSE(model.estimate(centre, EstimationMethod::InverseDistance, motions, source, 0u, &v, &support));
  // A smooth (linear) motion field: RBF interpolates it better than the IDW average when the
  // neighbours lie on one side.
  for (std::size_t i = 0; i < layout.markers.size(); ++i) {
    motions[i] = Eigen::Vector3d(0.0, 0.3 * layout.markers[i].neutral_position.x(), 0.0);
  }
  for (const Neighbour& nb : model.neighbours(centre)) {
    source[nb.index] = layout.markers[nb.index].neutral_position.x() < layout.markers[centre].neutral_position.x() + 1e-9 ? 1 : 0;
  }
  Eigen::Vector3d idw, rbf;
  ASSERT_TRUE(model.estimate(centre, EstimationMethod::InverseDistance, motions, source, 0u, &idw, &support));
  ASSERT_TRUE(model.estimate(centre, EstimationMethod::RadialBasis, motions, source, 0u, &rbf, &support));
  EXPECT_LT((rbf - motions[centre]).norm(), (idw - motions[centre]).norm());
  EXPECT_LT((rbf - motions[centre]).norm(), 0.0005);
  // The linear field reads the slope off the one-sided neighbours: nearly exact, where their mean
  // lags by the slope times their mean distance (only the gradient's ridge holds it back).
  Eigen::Vector3d linear;
  ASSERT_TRUE(model.estimate(centre, EstimationMethod::LinearField, motions, source, 0u, &linear, &support));
  std::printf("[ linear ] one-sided neighbours of a linear field: IDW %.4f mm off, linear field %.4f mm off\n",
              1e3 * (idw - motions[centre]).norm(), 1e3 * (linear - motions[centre]).norm());
  EXPECT_GT((idw - motions[centre]).norm(), 0.0005);
  EXPECT_LT((linear - motions[centre]).norm(), 0.1 * (idw - motions[centre]).norm());
  // With fewer than 4 sources it is eq. 9.
  std::fill(source.begin(), source.end(), 0);
  source[a.index] = source[b.index] = 1;
  ASSERT_TRUE(model.estimate(centre, EstimationMethod::LinearField, motions, source, 0u, &linear, &support));
  ASSERT_TRUE(model.estimate(centre, EstimationMethod::InverseDistance, motions, source, 0u, &idw, &support));
  EXPECT_LT((linear - idw).norm(), 1e-12);
}

TEST(TrackerParamsValidation, BadValuesNameTheParameter) {
  const MarkerLayout layout = gridLayout();
  auto expectNamed = [&](TrackerParams p, const std::string& name) {
    try {
      MarkerTracker tracker(layout, p);
      ADD_FAILURE() << name << " accepted";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(name), std::string::npos) << e.what();
    }
  };
  TrackerParams p;
  p.search_radius = 0.0;
  expectNamed(p, "search_radius");
  p = TrackerParams();
  p.jf_threshold = -1.0;
  expectNamed(p, "jf_threshold");
  p = TrackerParams();
  p.neighbours.alpha = 1.5;
  expectNamed(p, "alpha");
  p = TrackerParams();
  p.neighbours.jf_neighbours = 1;
  expectNamed(p, "jf_neighbours");
  p.neighbours.jf_neighbours = 33;
  expectNamed(p, "jf_neighbours");
  p = TrackerParams();
  p.neighbours.radius = std::nan("");
  expectNamed(p, "neighbour_radius");
  p = TrackerParams();
  p.reference_spacing = std::nan("");
  expectNamed(p, "reference_spacing");
  p = TrackerParams();
  p.reference_spacing = -0.001;
  expectNamed(p, "reference_spacing");
  p = TrackerParams();
  p.estimate_refinements = -1;
  expectNamed(p, "estimate_refinements");
  p = TrackerParams();
  p.low_rank.modes = -1;
  expectNamed(p, "low_rank_modes");
  p.low_rank.modes = 65;
  expectNamed(p, "low_rank_modes");
  EXPECT_THROW(MarkerTracker(MarkerLayout(), TrackerParams()), std::invalid_argument);
}

// ---- Tracker, small scenes -----------------------------------------------------------------------
TEST(MarkerTracker, PerfectCandidatesAreTrackedExactlyInLayoutOrder) {
  const MarkerLayout layout = gridLayout(2);
  MarkerTracker tracker(layout, TrackerParams());
  for (int f = 0; f < 30; ++f) {
    const Eigen::Vector3d shift(0.0, 0.0001 * f, 0.0);  // 3 mm/s of facial motion
    const std::vector<Eigen::Vector3d> truth = neutral(layout, shift);
    const MarkerFrame out = tracker.process(perfectCandidates(layout, truth, f * kFrame));
    ASSERT_EQ(out.markers.size(), layout.markers.size());
    EXPECT_EQ(out.num_tracked, layout.markers.size());
    EXPECT_EQ(out.num_estimated + out.num_lost + out.num_false_tracking + out.num_conflicts, 0u);
    for (std::size_t i = 0; i < layout.markers.size(); ++i) {
      EXPECT_EQ(out.markers[i].id, layout.markers[i].id);
      EXPECT_EQ(out.markers[i].status, MarkerStatus::Tracked);
      EXPECT_LT((out.markers[i].position - truth[i]).norm(), 1e-12);
      EXPECT_EQ(out.markers[i].views, viewBit(View::Frontal) | viewBit(View::LeftMirror));
      EXPECT_GE(out.markers[i].quality, 0.5f);
      EXPECT_LE(out.markers[i].quality, 1.0f);
    }
  }
}

TEST(MarkerTracker, MissingMarkerIsEstimatedFromNeighboursAndKeepsFollowing) {
  const MarkerLayout layout = gridLayout();
  MarkerTracker tracker(layout, TrackerParams());
  const int missing = 3 + 3 * 7 + 3;
  for (int f = 0; f < 120; ++f) {
    const Eigen::Vector3d shift(0.0, 0.00005 * f, 0.0);  // the whole face moves 6 mm
    const std::vector<Eigen::Vector3d> truth = neutral(layout, shift);
    const MarkerFrame out =
        tracker.process(perfectCandidates(layout, truth, f * kFrame, f >= 10 ? std::vector<int>{missing} : std::vector<int>{}));
    if (f < 10) continue;
    EXPECT_EQ(out.markers[missing].status, MarkerStatus::Estimated) << f;
    EXPECT_LT((out.markers[missing].position - truth[missing]).norm(), 1e-9) << f;  // a uniform motion is exact
    EXPECT_GT(out.markers[missing].quality, 0.0f);
    EXPECT_LT(out.markers[missing].quality, 0.5f);
    EXPECT_EQ(out.num_estimated, 1u);
  }
}

// A 3x3 hole in a face whose motion grows linearly across it. The passes fill the hole's ring from
// the tracked markers outside it, all on one side of each ring marker; the linear field they are
// fitted with extrapolates the slope, held back a little by its ridge, and the centre leans on the
// ring. Estimated again from the whole filled neighbourhood (tracked and estimated), the hole comes
// nearer still. Twelve neighbours: the 8, 11.3 and 16 mm rings of the grid, symmetric about every
// marker of the hole.
TEST(MarkerTracker, EstimatesOfAHoleAreRefinedFromTheirWholeNeighbourhood) {
  const MarkerLayout layout = gridLayout();
  std::vector<int> hole;
  for (int r = 2; r <= 4; ++r) {
    for (int c = 2; c <= 4; ++c) hole.push_back(3 + 7 * r + c);
  }
  auto holeRms = [&](int refinements) {
    TrackerParams params;
    params.neighbours.max_neighbours = 12;
    params.estimate_refinements = refinements;
    MarkerTracker tracker(layout, params);
    double sq = 0.0;
    for (int f = 0; f < 30; ++f) {
      // z motion = gradient * x, the gradient growing to 0.1 (3.2 mm at the grid's sides).
      const double gradient = 0.1 * f / 29.0;
      std::vector<Eigen::Vector3d> truth = neutral(layout);
      for (std::size_t i = 3; i < truth.size(); ++i) truth[i].z() += gradient * truth[i].x();
      const MarkerFrame out = tracker.process(perfectCandidates(layout, truth, f * kFrame, hole));
      if (f < 29) continue;
      for (const int i : hole) {
        EXPECT_EQ(out.markers[i].status, MarkerStatus::Estimated) << i;
        sq += (out.markers[i].position - truth[i]).squaredNorm();
      }
    }
    return std::sqrt(sq / hole.size());
  };
  const double passes_only = holeRms(0), refined = holeRms(2);
  std::printf("[ hole ] 3x3 hole in a linear motion field: estimate RMS %.3f mm after the passes, %.3f mm refined twice\n",
              1e3 * passes_only, 1e3 * refined);
  EXPECT_LT(passes_only, 0.0001);  // eq. 9's mean of one side's motions lags by about 0.4 mm here
  EXPECT_GT(passes_only, 1e-6);    // one-sided fits are not exact
  EXPECT_LT(refined, 0.6 * passes_only);
}

// The middle of a bulge (a puffed cheek) moves twice as far as the grid's edge; its neighbours'
// mean lags behind it. Once it has been tracked through a few cycles of the motion, the marker's
// learnt neighbour model carries its own share of the motion into its estimate while it is hidden:
// far nearer its truth than its neighbours' mean, which is where eq. 9 alone puts it.
TEST(MarkerTracker, AHiddenMarkerKeepsTheShareOfTheMotionItHadWhenTracked) {
  const MarkerLayout layout = gridLayout();
  MarkerTracker tracker(layout, TrackerParams());
  auto truthAt = [&](int f) {
    std::vector<Eigen::Vector3d> truth = neutral(layout);
    const double swell = 0.006 * std::sin(2.0 * M_PI * f / 40.0);  // 6 mm at the edge, 12 mm in the middle
    for (std::size_t i = 3; i < truth.size(); ++i) {
      const double r2 = (layout.markers[i].neutral_position - layout.markers[kGridCentre].neutral_position).squaredNorm();
      truth[i].z() -= swell * (1.0 + std::exp(-r2 / (0.01 * 0.01)));
    }
    return truth;
  };
  double sq_estimate = 0.0, sq_mean = 0.0;
  int hidden_frames = 0;
  for (int f = 0; f < 200; ++f) {
    const std::vector<Eigen::Vector3d> truth = truthAt(f);
    const bool hidden = f >= 120;
    const MarkerFrame out = tracker.process(perfectCandidates(
        layout, truth, f * kFrame, hidden ? std::vector<int>{static_cast<int>(kGridCentre)} : std::vector<int>{}));
    if (!hidden) continue;
    ASSERT_EQ(out.markers[kGridCentre].status, MarkerStatus::Estimated) << f;
    sq_estimate += (out.markers[kGridCentre].position - truth[kGridCentre]).squaredNorm();
    // Eq. 9 over the 8 nearest neighbours (the grid's first two rings, all tracked).
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    double weight = 0.0;
    for (std::size_t i = 3; i < truth.size(); ++i) {
      const double d = (layout.markers[i].neutral_position - layout.markers[kGridCentre].neutral_position).norm();
      if (i == kGridCentre || d > 0.012) continue;
      const double w = 1.0 / (d + TrackerParams().neighbours.kc);
      mean += w * (truth[i] - layout.markers[i].neutral_position);
      weight += w;
    }
    sq_mean += (layout.markers[kGridCentre].neutral_position + mean / weight - truth[kGridCentre]).squaredNorm();
    ++hidden_frames;
  }
  const double rms_estimate = std::sqrt(sq_estimate / hidden_frames), rms_mean = std::sqrt(sq_mean / hidden_frames);
  std::printf("[ bulge ] hidden middle of a bulge: estimate RMS %.3f mm, its neighbours' mean %.3f mm off\n", 1e3 * rms_estimate,
              1e3 * rms_mean);
  EXPECT_GT(rms_mean, 0.001);  // the neighbours' mean lags by millimetres
  EXPECT_LT(rms_estimate, 0.3 * rms_mean);
}

// A stretch: the grid's right side moves, its left side stays, and the middle column (a marker
// between a moving chin and a still cheek) moves half as far. Hidden together with the still column
// beside it, the middle marker's nearest known neighbours are moving ones; their mean, and a gain on
// it learnt while every neighbour was tracked, put it where they are. The relation each neighbour
// kept with it (half the right side's motion, nothing of the left's) puts it where it is.
TEST(MarkerTracker, AHiddenMarkerBetweenAMovingAndAStillSideStretchesWithThem) {
  const MarkerLayout layout = gridLayout();
  MarkerTracker tracker(layout, TrackerParams());
  std::vector<int> hidden_set;
  for (std::size_t i = 3; i < layout.markers.size(); ++i) {
    const int column = static_cast<int>((i - 3) % 7);
    if (column == 2 || column == 3) hidden_set.push_back(static_cast<int>(i));
  }
  double sq = 0.0;
  int hidden_frames = 0;
  for (int f = 0; f < 240; ++f) {
    std::vector<Eigen::Vector3d> truth = neutral(layout);
    const double opening = 0.006 * (0.5 - 0.5 * std::cos(2.0 * M_PI * f / 45.0));  // 0..6 mm
    for (std::size_t i = 3; i < truth.size(); ++i) {
      const int column = static_cast<int>((i - 3) % 7);
      truth[i].y() -= opening * (column < 3 ? 0.0 : column == 3 ? 0.5 : 1.0);
    }
    const bool hidden = f >= 150;
    const MarkerFrame out =
        tracker.process(perfectCandidates(layout, truth, f * kFrame, hidden ? hidden_set : std::vector<int>{}));
    if (!hidden) continue;
    ASSERT_EQ(out.markers[kGridCentre].status, MarkerStatus::Estimated) << f;
    sq += (out.markers[kGridCentre].position - truth[kGridCentre]).squaredNorm();
    ++hidden_frames;
  }
  const double rms = std::sqrt(sq / hidden_frames);
  std::printf("[ stretch ] hidden marker between a moving and a still side (3 mm of its own motion): estimate RMS %.3f mm\n",
              1e3 * rms);
  EXPECT_LT(rms, 0.0001);  // eq. 9 through a gain learnt on the neighbours' mean stays above
}

// A puffed cheek hidden with its whole neighbourhood: the middle swells far more than the known
// neighbours around the hidden patch (more than a relation's largest gain), while the jaw opens
// independently. Its neighbours' relations put it at a share of the swell; the low-rank model of the
// whole face, learnt while every marker was tracked, reads the swell off every marker that sees
// some of it; blended with the neighbours' estimate by how well each explained the middle while it
// was seen, it takes a good part of the miss away.
TEST(MarkerTracker, AMarkerHiddenWithItsNeighbourhoodFollowsTheWholeFacesMotion) {
  const MarkerLayout layout = gridLayout();
  const Eigen::Vector3d centre = layout.markers[kGridCentre].neutral_position;
  std::vector<int> hidden_set;
  for (std::size_t i = 3; i < layout.markers.size(); ++i) {
    const Eigen::Vector3d d = layout.markers[i].neutral_position - centre;
    if (std::abs(d.x()) < 0.009 && std::abs(d.y()) < 0.009) hidden_set.push_back(static_cast<int>(i));
  }
  auto truthAt = [&](int f) {
    std::vector<Eigen::Vector3d> truth = neutral(layout);
    const double swell = 0.004 * (1.0 - std::cos(2.0 * M_PI * f / 50.0));    // 0..8 mm in the middle
    const double opening = 0.002 * (1.0 - std::cos(2.0 * M_PI * f / 37.0));  // 0..4 mm at the bottom row
    for (std::size_t i = 3; i < truth.size(); ++i) {
      const Eigen::Vector3d d = layout.markers[i].neutral_position - centre;
      truth[i].z() -= swell * std::exp(-d.squaredNorm() / (0.014 * 0.014));
      truth[i].y() -= opening * std::max(0.0, -d.y() / 0.024);
    }
    return truth;
  };
  auto hiddenRms = [&](int modes) {
    TrackerParams params;
    params.low_rank.modes = modes;
    MarkerTracker tracker(layout, params);
    double sq = 0.0;
    int frames = 0;
    for (int f = 0; f < 300; ++f) {
      const std::vector<Eigen::Vector3d> truth = truthAt(f);
      const bool hidden = f >= 180;
      const MarkerFrame out =
          tracker.process(perfectCandidates(layout, truth, f * kFrame, hidden ? hidden_set : std::vector<int>{}));
      if (!hidden) continue;
      EXPECT_EQ(out.markers[kGridCentre].status, MarkerStatus::Estimated) << f;
      sq += (out.markers[kGridCentre].position - truth[kGridCentre]).squaredNorm();
      ++frames;
    }
    return std::sqrt(sq / frames);
  };
  const double without = hiddenRms(0), with = hiddenRms(TrackerParams().low_rank.modes);
  std::printf(
      "[ puff ] middle of a swell hidden with its neighbourhood: estimate RMS %.3f mm from the neighbours, %.3f mm "
      "with the low-rank model\n",
      1e3 * without, 1e3 * with);
  EXPECT_GT(without, 0.0012);  // the neighbours' relations miss over a millimetre of the swell
  EXPECT_LT(with, 0.75 * without);
  EXPECT_LT(with, 0.0011);
}

TEST(MarkerTracker, StatsCountTheWorkOfTheFrame) {
  const MarkerLayout layout = gridLayout();
  MarkerTracker tracker(layout, TrackerParams());
  const int missing = 3 + 3 * 7 + 3;
  for (int f = 0; f < 20; ++f) {
    const std::vector<Eigen::Vector3d> truth = neutral(layout, Eigen::Vector3d(0.0, 0.00005 * f, 0.0));
    const MarkerFrame out =
        tracker.process(perfectCandidates(layout, truth, f * kFrame, f >= 10 ? std::vector<int>{missing} : std::vector<int>{}));
    const TrackerStats& s = tracker.lastStats();
    // Every candidate lies in its own marker's gate only; nothing is re-acquired.
    EXPECT_EQ(s.gate_pairs, out.num_tracked) << f;
    EXPECT_EQ(s.propagated + s.seeded, 0u) << f;
    if (f < 10) {
      EXPECT_EQ(s.reacquiring, 0u) << f;
      EXPECT_EQ(s.propagation_rounds, 0u) << f;
      EXPECT_EQ(s.estimation_passes, 0u) << f;
    } else {
      // The missing marker tries re-acquisition from its neighbours (one round, one re-prediction,
      // no candidate) and is estimated in one pass.
      EXPECT_EQ(s.reacquiring, 1u) << f;
      EXPECT_EQ(s.propagation_rounds, 1u) << f;
      EXPECT_EQ(s.propagation_examined, 1u) << f;
      EXPECT_EQ(s.estimation_passes, 1u) << f;
      EXPECT_EQ(out.num_estimated, 1u) << f;
    }
  }
}

TEST(MarkerTracker, GhostInPlaceOfAMissingMarkerIsFalseTracking) {
  const MarkerLayout layout = gridLayout();
  MarkerTracker tracker(layout, TrackerParams());
  const int victim = 3 + 2 * 7 + 3;
  std::vector<Eigen::Vector3d> truth = neutral(layout);
  for (int f = 0; f < 5; ++f) tracker.process(perfectCandidates(layout, truth, f * kFrame));
  // The victim's blob is gone; a ghost 3.5 mm off (inside the gate) takes its place.
  CandidateFrame frame = perfectCandidates(layout, truth, 5 * kFrame, {victim});
  Candidate ghost;
  ghost.position = truth[victim] + Eigen::Vector3d(0.0025, 0.0, -0.0025);
  ghost.frontal_blob = 900;
  ghost.right_blob = 901;
  frame.candidates.push_back(ghost);
  const MarkerFrame out = tracker.process(frame);
  EXPECT_EQ(out.num_false_tracking, 1u);
  EXPECT_GT(tracker.lastJudgement()[victim], tracker.params().jf_threshold);
  EXPECT_EQ(out.markers[victim].status, MarkerStatus::Estimated);
  EXPECT_LT((out.markers[victim].position - truth[victim]).norm(), 1e-9);
  // Without rectification the ghost is taken.
  TrackerParams off;
  off.rectification = false;
  MarkerTracker plain(layout, off);
  for (int f = 0; f < 5; ++f) plain.process(perfectCandidates(layout, truth, f * kFrame));
  const MarkerFrame derailed = plain.process(frame);
  EXPECT_EQ(derailed.markers[victim].status, MarkerStatus::Tracked);
  EXPECT_LT((derailed.markers[victim].position - ghost.position).norm(), 1e-12);
}

// The middle of a cheek puff rises away from the two neighbours still in view (the others are
// hidden): two motions that agree give Ω no spread, and JF alone would call the marker's own
// candidate, right where its track predicts it, a false tracking. Too few neighbours to overrule
// the marker's own track: it stays tracked. With its neighbours in view the same rise is judged.
TEST(MarkerTracker, TwoNeighboursInViewDoNotOverruleAMarkersOwnTrack) {
  const MarkerLayout layout = gridLayout();
  const int victim = static_cast<int>(kGridCentre);
  // Every facial marker within the neighbour radius of the victim but the two beside it in its row.
  std::vector<int> hidden;
  const double radius = TrackerParams().neighbours.radius;
  for (std::size_t j = 0; j < layout.markers.size(); ++j) {
    const double d = (layout.markers[j].neutral_position - layout.markers[victim].neutral_position).norm();
    if (!layout.markers[j].head_marker && j != kGridCentre && j != kGridCentre - 1 && j != kGridCentre + 1 && d <= radius)
      hidden.push_back(static_cast<int>(j));
  }
  ASSERT_EQ(hidden.size(), 18u);
  const auto rise = [&](int f) { return Eigen::Vector3d(0.0, 0.0, f < 10 ? 0.0 : -0.0003 * (f - 9)); };
  MarkerTracker tracker(layout, TrackerParams());
  for (int f = 0; f < 30; ++f) {
    std::vector<Eigen::Vector3d> truth = neutral(layout);
    truth[victim] += rise(f);
    const MarkerFrame out = tracker.process(perfectCandidates(layout, truth, f * kFrame, f >= 5 ? hidden : std::vector<int>{}));
    EXPECT_EQ(out.markers[victim].status, MarkerStatus::Tracked) << f;
    EXPECT_LT((out.markers[victim].position - truth[victim]).norm(), 1e-9) << f;
  }
  // The same rise with every neighbour in view is a motion none of them shares: JF rejects it.
  MarkerTracker seen(layout, TrackerParams());
  bool rejected = false;
  for (int f = 0; f < 30; ++f) {
    std::vector<Eigen::Vector3d> truth = neutral(layout);
    truth[victim] += rise(f);
    rejected =
        rejected || seen.process(perfectCandidates(layout, truth, f * kFrame)).markers[victim].status != MarkerStatus::Tracked;
  }
  EXPECT_TRUE(rejected);
}

TEST(MarkerTracker, TwoValidMotionsSharingABlobAreAConflict) {
  const MarkerLayout layout = gridLayout();
  MarkerTracker tracker(layout, TrackerParams());
  const int a = 3 + 3 * 7 + 3, b = a + 1;
  std::vector<Eigen::Vector3d> truth = neutral(layout);
  for (int f = 0; f < 5; ++f) tracker.process(perfectCandidates(layout, truth, f * kFrame));
  // b's candidate reuses a's frontal blob (a wrong pairing that happens to lie near b).
  CandidateFrame frame = perfectCandidates(layout, truth, 5 * kFrame, {b});
  Candidate wrong;
  wrong.position = truth[b] + Eigen::Vector3d(0.0003, 0.0, 0.0);
  wrong.frontal_blob = a;
  wrong.left_blob = 700;
  frame.candidates.push_back(wrong);
  const MarkerFrame out = tracker.process(frame);
  EXPECT_EQ(out.num_conflicts, 1u);
  EXPECT_EQ(out.markers[a].status, MarkerStatus::Tracked);  // exactly at its prediction
  EXPECT_EQ(out.markers[b].status, MarkerStatus::Estimated);
  EXPECT_EQ(out.num_false_tracking, 0u);
}

// Two markers close together in the frontal view: a's frontal blob also pairs with b's mirror blob,
// a crossed pairing whose rays miss each other by 0.15 mm. The face moves 0.6 mm at once, and the
// crossed pairing lies nearer a's prediction than a's own candidate: a must still take its own
// (whose rays meet), and b keeps its mirror blob.
TEST(MarkerTracker, ACrossedPairingIsNotTakenOverTheTruePairingOfItsBlob) {
  const MarkerLayout layout = gridLayout();
  MarkerTracker tracker(layout, TrackerParams());
  const int a = kGridCentre, b = a + 1;
  for (int f = 0; f < 5; ++f) tracker.process(perfectCandidates(layout, neutral(layout), f * kFrame));
  const std::vector<Eigen::Vector3d> truth = neutral(layout, Eigen::Vector3d(0.0006, 0.0, 0.0));
  CandidateFrame frame = perfectCandidates(layout, truth, 5 * kFrame);
  addCrossedPairing(frame, layout.markers[a].neutral_position + Eigen::Vector3d(0.0001, 0.0, 0.0), a, b);
  const MarkerFrame out = tracker.process(frame);
  EXPECT_EQ(out.markers[a].status, MarkerStatus::Tracked);
  EXPECT_LT((out.markers[a].position - truth[a]).norm(), 1e-9);
  EXPECT_EQ(out.markers[b].status, MarkerStatus::Tracked);
  EXPECT_LT((out.markers[b].position - truth[b]).norm(), 1e-9);
  EXPECT_EQ(out.num_conflicts, 0u);
}

// Seeding (the face seen again after it was lost, nothing tracked to propagate from) takes no
// crossed pairing either: marker a's own candidate is missing and the nearest to it pairs b's
// frontal blob with a's left one, while b's true pairing of that frontal blob meets far better.
// Taken, the ghost would also have kept b's blob from b.
TEST(MarkerTracker, SeedingTakesNoCrossedPairing) {
  const MarkerLayout layout = gridLayout();
  MarkerTracker tracker(layout, TrackerParams());
  const int a = kGridCentre, b = a + 1;
  const std::vector<Eigen::Vector3d> truth = neutral(layout);
  int f = 0;
  for (; f < 5; ++f) tracker.process(perfectCandidates(layout, truth, f * kFrame));
  for (; f < 45; ++f) {
    CandidateFrame hidden;
    hidden.stamp = f * kFrame;
    tracker.process(hidden);
  }
  CandidateFrame frame = perfectCandidates(layout, truth, f * kFrame, {a});
  addCrossedPairing(frame, layout.markers[a].neutral_position + Eigen::Vector3d(0.0001, 0.0, 0.0), b, a);
  const MarkerFrame out = tracker.process(frame);
  EXPECT_NE(out.markers[a].status, MarkerStatus::Tracked);
  EXPECT_LT(out.markers[a].candidate, 0);
  EXPECT_EQ(out.markers[b].status, MarkerStatus::Tracked);
  EXPECT_LT((out.markers[b].position - truth[b]).norm(), 1e-9);
}

// A candidate whose rays meet far better makes another of its blob a crossed pairing only if both
// are of one colour: a candidate of another colour sharing a's frontal blob (not from
// triangulation, which gives a blob's candidates its colour) leaves a's candidate alone.
TEST(MarkerTracker, OnlyACandidateOfTheSameColourMakesACrossedPairing) {
  const MarkerLayout layout = gridLayout(2);
  const int a = kGridCentre;
  for (const bool same_colour : {false, true}) {
    MarkerTracker tracker(layout, TrackerParams());
    for (int f = 0; f < 5; ++f) tracker.process(perfectCandidates(layout, neutral(layout), f * kFrame));
    CandidateFrame frame = perfectCandidates(layout, neutral(layout), 5 * kFrame);
    for (Candidate& c : frame.candidates) c.residual = c.frontal_blob == a ? 0.0002 : 0.00001;
    Candidate other;
    other.position = layout.markers[a].neutral_position + Eigen::Vector3d(0.0, 0.0, 0.05);  // in no gate
    other.colour_class =
        static_cast<std::uint8_t>(same_colour ? layout.markers[a].colour_class : 1 - layout.markers[a].colour_class);
    other.frontal_blob = a;
    other.left_blob = 800;
    other.mirrors = kMirrorLeftBit;
    other.residual = 0.00001;
    frame.candidates.push_back(other);
    const MarkerFrame out = tracker.process(frame);
    EXPECT_EQ(out.markers[a].status, same_colour ? MarkerStatus::Estimated : MarkerStatus::Tracked) << same_colour;
    EXPECT_EQ(out.markers[a].candidate >= 0, !same_colour) << same_colour;
  }
}

TEST(MarkerTracker, HeadMarkersAreTrackedAndHeldRigid) {
  const MarkerLayout layout = gridLayout();
  MarkerTracker tracker(layout, TrackerParams());
  std::vector<Eigen::Vector3d> truth = neutral(layout, Eigen::Vector3d(0.0, 0.002, 0.0));
  truth[1] += Eigen::Vector3d(0.0004, 0.0, 0.0);  // head-pose residual: still valid
  MarkerFrame out = tracker.process(perfectCandidates(layout, truth, 0.0, {2}));
  EXPECT_EQ(out.markers[1].status, MarkerStatus::Tracked);
  EXPECT_TRUE(out.markers[1].head_marker);
  EXPECT_EQ(out.markers[2].status, MarkerStatus::Estimated);  // missing: rigid, at its neutral position
  EXPECT_LT((out.markers[2].position - layout.markers[2].neutral_position).norm(), 1e-12);
}

TEST(MarkerTracker, TimeGoingBackwardsResetsToTheLayout) {
  const MarkerLayout layout = gridLayout();
  MarkerTracker tracker(layout, TrackerParams());
  for (int f = 0; f < 40; ++f)
    tracker.process(perfectCandidates(layout, neutral(layout, Eigen::Vector3d(0.0, 0.0001 * f, 0.0)), 10.0 + f * kFrame));
  EXPECT_EQ(tracker.resets(), 0u);
  EXPECT_EQ(tracker.framesSinceReset(), 40u);
  // An earlier stamp (a bag looped): back to the neutral face, so the neutral candidates are found.
  const MarkerFrame out = tracker.process(perfectCandidates(layout, neutral(layout), 10.0));
  EXPECT_EQ(tracker.resets(), 1u);
  EXPECT_EQ(tracker.framesSinceReset(), 1u);
  EXPECT_EQ(out.num_tracked, layout.markers.size());
  tracker.reset();
  EXPECT_EQ(tracker.resets(), 2u);
  EXPECT_EQ(tracker.framesSinceReset(), 0u);
}

TEST(MarkerTracker, BadCandidatesAreIgnored) {
  const MarkerLayout layout = gridLayout();
  MarkerTracker tracker(layout, TrackerParams());
  CandidateFrame frame = perfectCandidates(layout, neutral(layout), 0.0);
  frame.candidates[5].position = Eigen::Vector3d::Constant(std::nan(""));
  frame.candidates[6].frontal_blob = -1;
  const MarkerFrame out = tracker.process(frame);
  EXPECT_EQ(out.markers[5].status, MarkerStatus::Estimated);
  EXPECT_TRUE(out.markers[5].position.allFinite());
  EXPECT_EQ(out.markers.size(), layout.markers.size());
}

// Two patches of skin that fold together (a large expression): each a 3x3 grid 8 mm apart, one
// colour, their nearest markers 24 mm apart on the neutral face, beyond each other's neighbourhood.
// The second patch slides until its marker b lies 1 mm beside the first patch's marker a. Both go
// missing, and are estimated where they are; then b's candidate alone comes back. It lies in a's
// gate and passes a's JF test (a's neighbours hold still, and 1 mm is within the test), but b's
// prediction is nearer: it is b's, and a must not take it.
namespace {
MarkerLayout foldLayout() {
  MarkerLayout layout;
  std::uint32_t id = 0;
  addHeadMarkers(layout, id);
  for (int patch = 0; patch < 2; ++patch) {
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) {
        MarkerSpec s;
        s.id = id++;
        s.name = "p" + std::to_string(patch) + "_" + std::to_string(r) + "_" + std::to_string(c);
        // Patch 0: x -8..8 mm, y -16..0 mm; patch 1: x 32..48 mm, y 0..16 mm.
        s.neutral_position = patch == 0 ? Eigen::Vector3d(0.008 * (c - 1), 0.008 * (r - 2), -0.05)
                                        : Eigen::Vector3d(0.032 + 0.008 * c, 0.008 * r, -0.05);
        layout.markers.push_back(s);
      }
    }
  }
  return layout;
}
constexpr int kFoldA = 3 + 2 * 3 + 2;  // patch 0, row 2 (y 0), column 2 (x 8 mm)
constexpr int kFoldB = 3 + 9;          // patch 1, row 0 (y 0), column 0 (x 32 mm)

// The fold's truth at frame f: patch 1 slides 23 mm towards patch 0 over frames 0..59, then holds.
std::vector<Eigen::Vector3d> foldTruth(const MarkerLayout& layout, int f) {
  std::vector<Eigen::Vector3d> truth = neutral(layout);
  const double slide = -0.023 * std::min(1.0, f / 59.0);
  for (int i = kFoldB; i < kFoldB + 9; ++i) truth[i].x() += slide;
  return truth;
}
}  // namespace

TEST(MarkerTracker, ACandidateNearerAnotherMissingMarkersPredictionIsNotTaken) {
  const MarkerLayout layout = foldLayout();
  ASSERT_NEAR((foldTruth(layout, 80)[kFoldA] - foldTruth(layout, 80)[kFoldB]).norm(), 0.001, 1e-9);
  {
    MarkerTracker tracker(layout, TrackerParams());
    for (int f = 0; f < 80; ++f) {
      const MarkerFrame out = tracker.process(perfectCandidates(layout, foldTruth(layout, f), f * kFrame,
                                                                f >= 60 ? std::vector<int>{kFoldA, kFoldB} : std::vector<int>{}));
      ASSERT_EQ(out.num_tracked, layout.markers.size() - (f >= 60 ? 2 : 0)) << f;
    }
    const MarkerFrame out = tracker.process(perfectCandidates(layout, foldTruth(layout, 80), 80 * kFrame, {kFoldA}));
    const std::vector<Eigen::Vector3d> truth = foldTruth(layout, 80);
    EXPECT_EQ(out.markers[kFoldA].status, MarkerStatus::Estimated);
    EXPECT_LT((out.markers[kFoldA].position - truth[kFoldA]).norm(), 1e-6);
    EXPECT_NE(out.markers[kFoldB].status, MarkerStatus::Lost);
    EXPECT_LT((out.markers[kFoldB].position - truth[kFoldB]).norm(), 1e-6);
  }
}

// The same fold with a tracked throughout and b missing once the patches meet: b is estimated 1 mm
// beside a, where its patch holds it. Then a's blob is lost and b's comes back. b's candidate lies
// in a's own gate, 1 mm from a's prediction, and passes a's JF test, but b's prediction is nearer:
// a must give it up (ESTIMATED where it is) and b takes it.
TEST(MarkerTracker, ACandidateAnotherMarkerPredictsBetterIsGivenUp) {
  const MarkerLayout layout = foldLayout();
  MarkerTracker tracker(layout, TrackerParams());
  for (int f = 0; f < 80; ++f) {
    const MarkerFrame out = tracker.process(
        perfectCandidates(layout, foldTruth(layout, f), f * kFrame, f >= 60 ? std::vector<int>{kFoldB} : std::vector<int>{}));
    ASSERT_EQ(out.markers[kFoldA].status, MarkerStatus::Tracked) << f;
    ASSERT_LT((out.markers[kFoldA].position - foldTruth(layout, f)[kFoldA]).norm(), 1e-9) << f;
  }
  const std::vector<Eigen::Vector3d> truth = foldTruth(layout, 80);
  const MarkerFrame out = tracker.process(perfectCandidates(layout, truth, 80 * kFrame, {kFoldA}));
  EXPECT_EQ(out.markers[kFoldA].status, MarkerStatus::Estimated);
  EXPECT_LT((out.markers[kFoldA].position - truth[kFoldA]).norm(), 0.0003);
  EXPECT_EQ(out.markers[kFoldB].status, MarkerStatus::Tracked);
  EXPECT_LT((out.markers[kFoldB].position - truth[kFoldB]).norm(), 1e-9);
  EXPECT_EQ(out.num_conflicts, 1u);
}

// Two markers whose images merge in the frontal view, beside two more of their neighbours. b was
// hidden while it slid from 7 mm to 2.5 mm beside a (and c 2 mm its way), so its estimate
// stayed behind; a was hidden for a frame. Then the merged frontal blob pairs with a's and with
// b's left blob: a's pairing (0.5 mm off a, the merged blob's centroid lies between them) meets
// worse than b's and is set aside as crossed, and b's lies in a's gate, nearer a's prediction
// than b's, and moves like c. Re-acquiring, a must not take b's candidate: both stay ESTIMATED.
TEST(MarkerTracker, AMergedBlobsPairingWithAnotherMarkersBlobIsNotTaken) {
  MarkerLayout layout;
  std::uint32_t id = 0;
  addHeadMarkers(layout, id);
  const Eigen::Vector3d origin(0.0, 0.0, -0.05);
  const Eigen::Vector3d offsets[4] = {{0.0, 0.0, 0.0}, {0.007, 0.0, 0.0}, {0.0, -0.008, 0.0}, {-0.008, 0.0, 0.0}};
  for (const Eigen::Vector3d& o : offsets) {
    MarkerSpec s;
    s.id = id++;
    s.name = "m" + std::to_string(s.id);
    s.neutral_position = origin + o;
    layout.markers.push_back(s);
  }
  const int a = 3, b = 4, c = 5;
  TrackerParams params;
  params.reference_spacing = 0.0;
  MarkerTracker tracker(layout, params);
  std::vector<Eigen::Vector3d> truth = neutral(layout);
  int f = 0;
  for (; f < 5; ++f) tracker.process(perfectCandidates(layout, truth, f * kFrame));
  for (; f < 11; ++f) {
    truth[b].x() -= 0.00075;  // hidden in every view while it slides towards a
    truth[c].x() += 0.002 / 6.0;
    const MarkerFrame out =
        tracker.process(perfectCandidates(layout, truth, f * kFrame, f < 10 ? std::vector<int>{b} : std::vector<int>{a, b}));
    ASSERT_EQ(out.markers[a].status, f < 10 ? MarkerStatus::Tracked : MarkerStatus::Estimated) << f;
  }
  ASSERT_NEAR((truth[b] - truth[a]).norm(), 0.0025, 1e-9);
  CandidateFrame frame = perfectCandidates(layout, truth, f * kFrame, {a, b});
  for (Candidate& cand : frame.candidates) cand.residual = 0.00001;
  Candidate own, other;
  own.position = truth[a] + Eigen::Vector3d(0.0005, 0.0, 0.0);
  own.frontal_blob = a;  // the merged blob
  own.left_blob = a;
  own.mirrors = kMirrorLeftBit;
  own.residual = 0.00008;
  other = own;
  other.position = truth[b];
  other.left_blob = b;
  other.residual = 0.00001;
  frame.candidates.push_back(own);
  frame.candidates.push_back(other);
  const MarkerFrame out = tracker.process(frame);
  EXPECT_NE(out.markers[a].status, MarkerStatus::Tracked);
  EXPECT_LT((out.markers[a].position - truth[a]).norm(), (out.markers[a].position - truth[b]).norm());
  EXPECT_NE(out.markers[b].status, MarkerStatus::Lost);
  EXPECT_LT((out.markers[b].position - truth[b]).norm(), (out.markers[b].position - truth[a]).norm());
}

// ---- Whole clips against the truth --------------------------------------------------------------
// 90 s of talking with expressions and head motion, 300 facial + 7 head markers, ghosts from wrong
// pairings in the epipolar bands, dropped blobs.
TEST(TrackerClip, SyntheticTalkingFaceKeepsEveryIdentity) {
  const RigConfig rig = loadRig(kRig);
  const SyntheticFace face(300, 3);
  const auto truth = [&](std::uint32_t f) { return face.truth(f); };
  TrackerParams params;
  const ClipReport on = runClip(face.layout(), truth, 2700, rig, params, CandidateOptions());
  print("synthetic talking, rectification on", on);
  EXPECT_EQ(on.frames, 2700u);
  EXPECT_EQ(on.identity_swaps, 0u);
  EXPECT_EQ(on.missing_outputs, 0u);
  EXPECT_LE(on.tracked_rms, 0.0005);
  EXPECT_LE(on.estimated_rms, 0.002);
  EXPECT_GT(on.estimated, 0u);
  EXPECT_GT(on.ghosts_per_marker, 0.5);  // the clip really has ghosts
  EXPECT_LT(derailedAt(on, 1.0), 0.01);

  params.rectification = false;
  const ClipReport off = runClip(face.layout(), truth, 2700, rig, params, CandidateOptions());
  print("synthetic talking, rectification off", off);
  // Plain Kalman tracking derails (paper Fig. 12/14: about a third of the markers).
  EXPECT_GT(off.identity_swaps, 50u);
  EXPECT_GT(derailedAt(off, 1.0), 0.15);
  EXPECT_GT(derailedAt(off, 1.0), derailedAt(off, 0.1));  // errors accumulate
  EXPECT_GT(off.tracked_rms, 2.0 * on.tracked_rms);
}

TEST(TrackerClip, RbfEstimationOnAShorterClip) {
  const RigConfig rig = loadRig(kRig);
  const SyntheticFace face(300, 5);
  TrackerParams params;
  params.estimation = EstimationMethod::RadialBasis;
  const ClipReport r = runClip(
      face.layout(), [&](std::uint32_t f) { return face.truth(f); }, 900, rig, params, CandidateOptions());
  print("synthetic talking, RBF estimation", r);
  EXPECT_EQ(r.identity_swaps, 0u);
  EXPECT_EQ(r.missing_outputs, 0u);
  EXPECT_LE(r.tracked_rms, 0.0005);
  EXPECT_LE(r.estimated_rms, 0.002);
}

// The same face moved by REAL captured facial and head motion (AnimFace JawMoCap, 26 s).
TEST(TrackerClip, RealJawMotionKeepsEveryIdentity) {
  const RigConfig rig = loadRig(kRig);
  const SyntheticFace face(300, 3);
  const RealMotionFace real(face, std::string(MIRROR_MOCAP_TEST_DATA_DIR) + "/animface_bournemouth/JawMoCap.csv");
  const std::uint32_t frames = real.frames(29.97);
  EXPECT_GT(frames, 700u);
  // The captured motion is real: the chin moves by centimetres, the forehead hardly.
  double chin = 0.0;
  for (std::uint32_t f = 0; f < frames; f += 10) {
    const Truth t = real.truth(f);
    const Eigen::Isometry3d inv = t.head_pose.inverse();
    for (std::size_t i = 0; i < face.layout().markers.size(); ++i) {
      chin = std::max(chin, (inv * t.positions[i] - face.layout().markers[i].neutral_position).norm());
    }
  }
  std::printf("largest facial displacement of the real clip: %.1f mm\n", chin * 1e3);
  EXPECT_GT(chin, 0.005);
  const auto truth = [&](std::uint32_t f) { return real.truth(f); };
  TrackerParams params;
  const ClipReport on = runClip(face.layout(), truth, frames, rig, params, CandidateOptions());
  print("real jaw motion, rectification on", on);
  EXPECT_EQ(on.identity_swaps, 0u);
  EXPECT_EQ(on.missing_outputs, 0u);
  EXPECT_LE(on.tracked_rms, 0.0005);
  EXPECT_LE(on.estimated_rms, 0.002);
  params.rectification = false;
  const ClipReport off = runClip(face.layout(), truth, frames, rig, params, CandidateOptions());
  print("real jaw motion, rectification off", off);
  EXPECT_GT(derailedAt(off, 1.0), 5.0 * std::max(0.002, derailedAt(on, 1.0)));
}

// Candidates from the core triangulation of projected blobs (centroid noise 0.15 px): real
// epipolar-band ghosts, 2- and 3-ray candidates sharing blobs.
TEST(TrackerClip, TriangulatedBlobsOfTheTalkingFace) {
  const RigConfig rig = loadRig(kRig);
  const SyntheticFace face(300, 3);
  CandidateOptions options;
  options.triangulate = true;
  const auto truth = [&](std::uint32_t f) { return face.truth(f); };
  TrackerParams params;
  const ClipReport on = runClip(face.layout(), truth, 900, rig, params, options);
  print("triangulated talking face, rectification on", on);
  EXPECT_EQ(on.identity_swaps, 0u);
  EXPECT_EQ(on.missing_outputs, 0u);
  EXPECT_LE(on.tracked_rms, 0.0005);
  EXPECT_LE(on.estimated_rms, 0.002);
  EXPECT_GT(on.ghosts_per_marker, 0.2);
  params.rectification = false;
  const ClipReport off = runClip(face.layout(), truth, 900, rig, params, options);
  print("triangulated talking face, rectification off", off);
  EXPECT_GT(derailedAt(off, 1.0), 5.0 * std::max(0.002, derailedAt(on, 1.0)));
}

// ---- Dense layouts: gates scaled to the marker spacing ------------------------------------------

// The 300-marker faces keep the radii as given; denser ones shrink them by their spacing.
TEST(TrackerGateScale, ShippedLayoutsKeepTheirGatesDenseOnesShrink) {
  const double reference = TrackerParams().reference_spacing;
  EXPECT_EQ(layoutGateScale(loadLayout(std::string(MIRROR_MOCAP_SOURCE_DIR) + "/config/simulated_layout.yaml"), reference), 1.0);
  EXPECT_EQ(
      layoutGateScale(loadLayout(std::string(MIRROR_MOCAP_SOURCE_DIR) + "/test/fixtures/blender_jaw/layout.yaml"), reference),
      1.0);
  EXPECT_EQ(layoutGateScale(SyntheticFace(300, 3).layout(), reference), 1.0);
  const SyntheticFace dense(1000, 3);
  const double scale = layoutGateScale(dense.layout(), reference);
  EXPECT_GT(scale, 0.45);
  EXPECT_LT(scale, 0.65);
  EXPECT_EQ(layoutGateScale(dense.layout(), 0.0), 1.0);
  const MarkerTracker tracker(dense.layout(), TrackerParams());
  EXPECT_DOUBLE_EQ(tracker.gateScale(), scale);
  EXPECT_DOUBLE_EQ(tracker.params().search_radius, scale * TrackerParams().search_radius);
  EXPECT_DOUBLE_EQ(tracker.params().neighbours.radius, scale * TrackerParams().neighbours.radius);
}

// 3000 markers on the synthetic talking face (2.3 mm apart): with the gate and neighbourhood fixed
// in millimetres a gate holds several markers' candidates, and JF rejects many more of them;
// scaled to the spacing, far fewer are rejected and the TRACKED error falls. Either way a marker
// gives up a candidate that a marker without one predicts about as well, so few identities swap.
TEST(TrackerGateScale, DenseFaceFalselyTracksFarLessWithScaledGates) {
  const RigConfig rig = loadRig(kRig);
  const SyntheticFace face(3000, 3);
  const auto truth = [&](std::uint32_t f) { return face.truth(f); };
  TrackerParams fixed;
  fixed.reference_spacing = 0.0;
  const ClipReport a = runClip(face.layout(), truth, 60, rig, fixed, CandidateOptions());
  const ClipReport b = runClip(face.layout(), truth, 60, rig, TrackerParams(), CandidateOptions());
  print("dense 3000, gates fixed", a);
  print("dense 3000, gates scaled", b);
  EXPECT_EQ(b.missing_outputs, 0u);
  EXPECT_GT(a.false_tracking_rate, 0.004);  // the clip is dense enough to show it
  EXPECT_LT(4 * b.false_tracking_rate, a.false_tracking_rate);
  EXPECT_LE(a.identity_swaps, 10u);
  EXPECT_LE(b.identity_swaps, 6u);
  EXPECT_LT(b.tracked_rms, 0.0005);
  EXPECT_LT(b.tracked_rms, 0.97 * a.tracked_rms);
  EXPECT_GE(b.tracked, a.tracked * 99 / 100);
}
