// Colour classes: the colours.yaml loader and the lookup-table 1-NN classifier.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <random>
#include <string>

#include "mirror_mocap/core/colour_classes.h"

using namespace mirror_mocap::core;

namespace {

std::string writeTemp(const std::string& name, const std::string& text) {
  const std::string path = ::testing::TempDir() + "/" + name;
  std::ofstream(path) << text;
  return path;
}

std::vector<ColourClass> fourClasses() {
  std::vector<ColourClass> c(4);
  c[0] = {"pink", {normalisedColour(1.0, 0.35, 0.6), normalisedColour(1.0, 0.45, 0.55)}};
  c[1] = {"cyan_green", {normalisedColour(0.3, 1.0, 0.75)}};
  c[2] = {"dark_blue", {normalisedColour(0.25, 0.35, 1.0), normalisedColour(0.2, 0.45, 1.0)}};
  c[3] = {"purple", {normalisedColour(0.7, 0.3, 1.0)}};
  return c;
}

void expectLoadError(const std::string& text, const std::string& expected_part) {
  const std::string path = writeTemp("colours_bad.yaml", text);
  try {
    loadColourClasses(path);
    FAIL() << "no error for:\n" << text;
  } catch (const std::runtime_error& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find(path), std::string::npos) << what;
    EXPECT_NE(what.find(expected_part), std::string::npos) << "expected '" << expected_part << "' in: " << what;
  }
}

}  // namespace

TEST(ColourClasses, LoadsTheShippedFile) {
  const auto classes = loadColourClasses(MIRROR_MOCAP_SOURCE_DIR "/config/colours.yaml");
  ASSERT_EQ(classes.size(), 4u);
  for (const auto& c : classes) {
    EXPECT_FALSE(c.name.empty());
    ASSERT_FALSE(c.samples.empty());
    for (const auto& s : c.samples) EXPECT_NEAR(s.norm(), 1.0, 1e-12);
  }
}

TEST(ColourClasses, SaveLoadRoundTrip) {
  const auto classes = fourClasses();
  const std::string path = ::testing::TempDir() + "/colours_roundtrip.yaml";
  saveColourClasses(classes, path, "test file\nsecond line");
  const auto back = loadColourClasses(path);
  ASSERT_EQ(back.size(), classes.size());
  for (size_t c = 0; c < classes.size(); ++c) {
    EXPECT_EQ(back[c].name, classes[c].name);
    ASSERT_EQ(back[c].samples.size(), classes[c].samples.size());
    for (size_t s = 0; s < classes[c].samples.size(); ++s) EXPECT_LT((back[c].samples[s] - classes[c].samples[s]).norm(), 2e-6);
  }
}

TEST(ColourClasses, LoaderNormalisesSamples) {
  const auto classes = loadColourClasses(writeTemp(
      "colours_scale.yaml", "%YAML 1.0\n---\nclasses:\n  - name: a\n    samples:\n      - [200, 0, 0]\n      - [3, 4, 0]\n"));
  ASSERT_EQ(classes.size(), 1u);
  EXPECT_LT((classes[0].samples[0] - Eigen::Vector3d(1, 0, 0)).norm(), 1e-12);
  EXPECT_LT((classes[0].samples[1] - Eigen::Vector3d(0.6, 0.8, 0)).norm(), 1e-12);
}

TEST(ColourClasses, LoaderErrorsNameFileAndKey) {
  const std::string head = "%YAML 1.0\n---\n";
  expectLoadError(head + "classes: []\n", "classes");
  expectLoadError(head + "colours:\n  - name: a\n    samples: [[1, 0, 0]]\n", "colours: unknown key");
  expectLoadError(head + "classes:\n  - name: a\n    samples: []\n", "classes[0].samples");
  expectLoadError(head + "classes:\n  - name: a\n", "classes[0].samples");
  expectLoadError(head + "classes:\n  - name: a\n    samples: [[1, .nan, 0]]\n", "classes[0].samples[0][1]: not finite");
  expectLoadError(head + "classes:\n  - name: a\n    samples: [[1, 0]]\n", "classes[0].samples[0]: expected 3");
  expectLoadError(head + "classes:\n  - name: a\n    samples: [[1, -1, 0]]\n", "negative");
  expectLoadError(head + "classes:\n  - name: a\n    samples: [[0, 0, 0]]\n", "all zero");
  expectLoadError(head + "classes:\n  - name: a\n    samples: [[1, 0, 0]]\n    colour: red\n", "classes[0].colour: unknown key");
  expectLoadError(head + "classes:\n  - name: a\n    samples: [[1, 0, 0]]\n  - name: a\n    samples: [[0, 1, 0]]\n", "duplicate");
  expectLoadError(head + "classes:\n  - samples: [[1, 0, 0]]\n", "classes[0].name");
  try {
    loadColourClasses("/nonexistent/colours.yaml");
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/colours.yaml"), std::string::npos);
  }
}

// The table is built from the 1-NN of each cell's centre: every colour must get exactly that.
TEST(ColourLookup, EqualsBruteForceOneNnOfTheCellCentre) {
  const auto classes = fourClasses();
  const ColourLookup lookup(classes);
  for (unsigned r = 0; r < 256; r += 3) {
    for (unsigned g = 0; g < 256; g += 3) {
      for (unsigned b = 0; b < 256; b += 5) {
        if (r + g + b == 0) continue;
        unsigned u, v;
        lookup.cell(r, g, b, &u, &v);
        ASSERT_LE(u + v, static_cast<unsigned>(ColourLookup::kBins));
        ASSERT_EQ(lookup.classify(r, g, b), nearestColourClass(classes, ColourLookup::cellCentreColour(u, v)))
            << r << " " << g << " " << b;
      }
    }
  }
}

// Against the exact colour, the table may differ only where the two nearest classes are closer
// than the cell's size allows to tell apart, and rarely.
TEST(ColourLookup, EqualsBruteForceOneNnUpToQuantisation) {
  const auto classes = fourClasses();
  const ColourLookup lookup(classes);
  std::mt19937 rng(7);
  std::uniform_int_distribution<int> byte(0, 255);
  int mismatches = 0, tested = 0;
  double worst_margin = 0.0;
  for (int i = 0; i < 400000; ++i) {
    const unsigned r = byte(rng), g = byte(rng), b = byte(rng);
    if (std::max({r, g, b}) < 40) continue;  // the extractor only classifies bright pixels
    ++tested;
    double nearest = 0.0, other = 0.0;
    const auto exact = nearestColourClass(classes, normalisedColour(r, g, b), &nearest, &other);
    // The cell's centre lies within ~1.5/kBins of the colour's chromaticity; the normalised colour
    // moves at most sqrt(3)x as much (|chromaticity| >= 1/sqrt(3)).
    const double max_shift = std::sqrt(3.0) * 1.5 * std::sqrt(2.0) / ColourLookup::kBins;
    if (lookup.classify(r, g, b) != exact) {
      ++mismatches;
      const double margin = std::sqrt(other) - std::sqrt(nearest);
      worst_margin = std::max(worst_margin, margin);
      EXPECT_LE(margin, 2.0 * max_shift) << r << " " << g << " " << b;
    }
  }
  EXPECT_LT(mismatches, tested * 1.5 / ColourLookup::kBins) << mismatches << " of " << tested;
  std::printf("lookup vs exact 1-NN: %d of %d differ (worst margin %.4f)\n", mismatches, tested, worst_margin);
}

TEST(ColourLookup, RejectsBadClasses) {
  EXPECT_THROW(ColourLookup(std::vector<ColourClass>{}), std::invalid_argument);
  EXPECT_THROW(ColourLookup(std::vector<ColourClass>{{"a", {}}}), std::invalid_argument);
  EXPECT_THROW(ColourLookup(std::vector<ColourClass>{{"a", {Eigen::Vector3d(1, 1, 0)}}}), std::invalid_argument);
}
