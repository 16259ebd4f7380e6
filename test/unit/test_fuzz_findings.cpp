// The inputs libFuzzer found (fuzz/findings/, see the README's Reliability section), each replayed
// against the reader it broke: the documented rejection, never a crash or another exception.
#include <gtest/gtest.h>
#include <opencv2/core.hpp>

#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iterator>
#include <typeinfo>
#include <string>
#include <vector>

#include "mirror_mocap/core/c3d.h"
#include "mirror_mocap/core/colour_classes.h"
#include "mirror_mocap/core/marker_layout.h"
#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/sim/face_model.h"
#include "../../fuzz/fuzz_common.h"
#include "mirror_mocap/core/extraction.h"

using namespace mirror_mocap::core;

namespace {

const std::string kFindings = std::string(MIRROR_MOCAP_SOURCE_DIR) + "/fuzz/findings/";

std::vector<std::uint8_t> slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  EXPECT_TRUE(in.good()) << path;
  return std::vector<std::uint8_t>((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

std::string tmpYaml(const std::string& name) {
  return ::testing::TempDir() + "/mirror_mocap_finding_" + std::to_string(getpid()) + "_" + name + ".yaml";
}

// Expects fn to throw std::runtime_error whose message names `path`; any other exception fails.
template <typename Fn>
void expectRejectedNaming(Fn fn, const std::string& path) {
  try {
    fn();
    ADD_FAILURE() << "accepted " << path;
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "not the documented std::runtime_error: " << typeid(e).name() << ": " << e.what();
  }
}

c3d::File smallFile(int first_frame, int frames, int points) {
  c3d::File f;
  f.point_rate = 60.0;
  f.first_frame = first_frame;
  for (int p = 0; p < points; ++p) f.labels.push_back("p" + std::to_string(p));
  for (int k = 0; k < frames; ++k) {
    std::vector<c3d::PointSample> row(static_cast<std::size_t>(points));
    for (int p = 0; p < points; ++p) {
      row[static_cast<std::size_t>(p)].x = static_cast<float>(k);
      row[static_cast<std::size_t>(p)].y = static_cast<float>(p);
      row[static_cast<std::size_t>(p)].z = 1.5f;
      row[static_cast<std::size_t>(p)].residual = 0.5f;
    }
    f.frames.push_back(row);
  }
  return f;
}

}  // namespace

// A parameter whose dimensions multiply past size_t: the element count wrapped, passed the bounds
// check as a few bytes, and the Int16 loop read far past the buffer (heap-buffer-overflow).
TEST(FuzzFindings, C3dParameterDimensionsOverflowAreRejected) {
  const std::vector<std::uint8_t> bytes = slurp(kFindings + "c3d_parameter_overflow");
  ASSERT_FALSE(bytes.empty());
  try {
    c3d::readFromBuffer(bytes, "overflow.c3d");
    ADD_FAILURE() << "accepted";
  } catch (const c3d::Error& e) {
    EXPECT_NE(std::string(e.what()).find("overflow.c3d"), std::string::npos) << e.what();
  }
}

// The finding reads as a trial of 0 frames starting at frame 2293761; the writer wrote its end as
// the start (1 frame), so the rewritten file was "truncated".
TEST(FuzzFindings, C3dRewriteOfTheFindingReadsBack) {
  const c3d::File first = c3d::readFromBuffer(slurp(kFindings + "c3d_roundtrip_first_frame"), "finding");
  EXPECT_EQ(first.frameCount(), 0);
  EXPECT_EQ(first.first_frame, 2293761);
  const c3d::File again = c3d::readFromBuffer(c3d::writeToBuffer(first), "rewritten");
  EXPECT_EQ(again.first_frame, first.first_frame);
  EXPECT_EQ(again.frameCount(), 0);
  EXPECT_EQ(again.labels, first.labels);
}

TEST(FuzzFindings, C3dFirstFramesBeyond16BitsAndEmptyTrialsRoundTrip) {
  // first frame above 65535 (the header holds 16 bits; TRIAL:ACTUAL_START_FIELD has 32), an empty
  // trial, and more than 65535 frames from frame 1 (the header's last frame saturates).
  for (const auto& [first_frame, frames] : std::vector<std::pair<int, int>>{{70000, 3}, {1, 0}, {70000, 0}, {1, 70000}}) {
    SCOPED_TRACE("first frame " + std::to_string(first_frame) + ", " + std::to_string(frames) + " frames");
    const c3d::File f = smallFile(first_frame, frames, 2);
    const std::vector<std::uint8_t> bytes = c3d::writeToBuffer(f);
    c3d::File back;
    ASSERT_NO_THROW(back = c3d::readFromBuffer(bytes, "roundtrip"));
    EXPECT_EQ(back.first_frame, first_frame);
    ASSERT_EQ(back.frameCount(), frames);
    EXPECT_EQ(back.lastFrame(), first_frame + frames - 1);
    if (frames > 0) {
      EXPECT_EQ(back.frames.back()[1].x, static_cast<float>(frames - 1));
      EXPECT_EQ(back.frames.back()[1].y, 1.0f);
    }
  }
}

// Text on which OpenCV's YAML parser threw std::length_error (rethrown from FileStorage::open),
// which escaped the readers: now yaml-cpp's parse error, naming the file.
TEST(FuzzFindings, YamlParserLengthErrorBecomesTheReadersError) {
  const std::vector<std::uint8_t> finding = slurp(kFindings + "yaml_length_error");
  ASSERT_GT(finding.size(), 1u);
  const std::string path = tmpYaml("length_error");
  {
    std::ofstream out(path, std::ios::binary);
    out.write(reinterpret_cast<const char*>(finding.data() + 1), static_cast<std::streamsize>(finding.size() - 1));
  }
  expectRejectedNaming([&] { loadLayout(path, 4, true); }, path);
  expectRejectedNaming([&] { loadRig(path); }, path);
  expectRejectedNaming([&] { loadColourClasses(path); }, path);
  expectRejectedNaming([&] { mirror_mocap::sim::loadLandmarkTable(path); }, path);
  std::remove(path.c_str());
}

// Text on which OpenCV 4.6's YAML parser did not return (a line dedented to a column no enclosing
// block uses; several documents; a NUL byte; text after '...'; a top-level sequence): every reader
// rejects it, naming the file, and returns (a hang fails the test by its timeout). And text after
// a first document on which yaml-cpp 0.7's YAML::LoadAll does not return (yaml_loadall_hang).
TEST(FuzzFindings, YamlParserHangsAreRejected) {
  for (const char* name : {"yaml_parser_hang", "yaml_parser_hang_documents", "yaml_parser_hang_sequence", "yaml_parser_hang_nul",
                           "yaml_parser_hang_document_end", "yaml_loadall_hang"}) {
    SCOPED_TRACE(name);
    const std::vector<std::uint8_t> finding = slurp(kFindings + name);
    ASSERT_GT(finding.size(), 1u);
    const std::string path = tmpYaml(name);
    {
      std::ofstream out(path, std::ios::binary);
      out.write(reinterpret_cast<const char*>(finding.data() + 1), static_cast<std::streamsize>(finding.size() - 1));
    }
    expectRejectedNaming([&] { loadColourClasses(path); }, path);
    expectRejectedNaming([&] { loadLayout(path, 4, true); }, path);
    expectRejectedNaming([&] { loadRig(path); }, path);
    expectRejectedNaming([&] { mirror_mocap::sim::loadLandmarkTable(path); }, path);
    std::remove(path.c_str());
  }
}

// A layout whose top level is not a map: FileStorage::operator[] threw cv::Exception.
TEST(FuzzFindings, LayoutWithoutATopLevelMapIsTheReadersError) {
  const std::vector<std::uint8_t> finding = slurp(kFindings + "yaml_layout_not_a_map");
  ASSERT_GT(finding.size(), 1u);
  const std::string path = tmpYaml("layout_not_a_map");
  {
    std::ofstream out(path, std::ios::binary);
    out.write(reinterpret_cast<const char*>(finding.data() + 1), static_cast<std::streamsize>(finding.size() - 1));
  }
  expectRejectedNaming([&] { loadLayout(path, 4, true); }, path);
  std::ofstream(path) << "- 1\n- 2\n";
  expectRejectedNaming([&] { loadLayout(path); }, path);
  std::ofstream(path) << "frame_id: [1, 2]\nmarkers: []\n";
  expectRejectedNaming([&] { loadLayout(path); }, path);
  std::remove(path.c_str());
}

// The findings' minimised texts (each once hung OpenCV's parser): each is rejected with what is
// wrong and, where the text has a place for it, its line.
TEST(FuzzFindings, MinimisedYamlFindingsAreRejectedWithTheirPlace) {
  const std::string path = tmpYaml("minimised");
  const auto expectError = [&](const std::string& text, const std::string& part) {
    SCOPED_TRACE(text);
    std::ofstream(path, std::ios::binary | std::ios::trunc) << text;
    try {
      loadColourClasses(path);
      ADD_FAILURE() << "accepted";
    } catch (const std::runtime_error& e) {
      const std::string what = e.what();
      EXPECT_NE(what.find("colours file '" + path + "'"), std::string::npos) << what;
      EXPECT_NE(what.find(part), std::string::npos) << what;
    }
  };
  // yaml_parser_hang: a dedent to a column no enclosing block uses.
  expectError("classes:\n      - [0.5, 0.3, 0.7]\n     ent\n      - [0.5, 0.4, 0.6]\n", "line 3, column");
  expectError("a:\n    b: 1\n  c: 2\n", "line 3, column");
  expectError("a:\n\tb: 1\n", "line 2");
  // yaml_parser_hang_nul: control characters.
  expectError(std::string("classes: \0 2\n", 13), "line 1, column 10: control character 0x00");
  expectError("classes: \x0b\n", "control character 0x0b");
  // yaml_parser_hang_document_end and _documents: several documents, content after '...'.
  expectError("classes:\n   - 1\n...- 2\n", "line 3");
  expectError("classes: 1\n...\nb: 2\n", "several YAML documents");
  expectError("a: 1\n---\nb: 2\n", "several YAML documents");
  expectError("%YAML 1.0\n      - [0.2, 0.3, 0.9]    #1.0\n---\n  - name: bpurple\"", "line");
  // yaml_parser_hang_sequence: a top level that is not a map.
  expectError("- a\n", "top level: not a map of keys");
  expectError("[1, 2]\n", "top level: not a map of keys");
  // Aliases that multiply into a huge tree are refused, not walked.
  std::string laughs = "a0: &a0 [x, x, x, x, x, x, x, x, x, x]\n";
  for (int i = 1; i < 9; ++i)
    laughs += "a" + std::to_string(i) + ": &a" + std::to_string(i) + " [*a" + std::to_string(i - 1) + ", *a" +
              std::to_string(i - 1) + ", *a" + std::to_string(i - 1) + ", *a" + std::to_string(i - 1) + ", *a" +
              std::to_string(i - 1) + ", *a" + std::to_string(i - 1) + ", *a" + std::to_string(i - 1) + ", *a" +
              std::to_string(i - 1) + ", *a" + std::to_string(i - 1) + ", *a" + std::to_string(i - 1) + "]\n";
  expectError(laughs, "nodes");
  // Deep nesting: yaml-cpp's depth limit, a parse error.
  expectError("classes: " + std::string(5000, '[') + "\n", "not valid YAML");
  std::remove(path.c_str());
}

// An image whose thin blob along the bottom edge was split into halves past the edge (a centroid
// below the last row). Decoded as fuzz_extraction does; every blob must lie in the image.
TEST(FuzzFindings, ExtractionSplitStaysInsideTheImage) {
  const std::vector<std::uint8_t> finding = slurp(kFindings + "extraction_split_past_edge");
  ASSERT_GT(finding.size(), mirror_mocap::fuzz::kExtractionHeaderSize);
  mirror_mocap::fuzz::ExtractionInputHeader h;
  std::memcpy(&h, finding.data(), sizeof h);
  const PixelFormat format = static_cast<PixelFormat>(h.format % 4);
  const int channels = channelsOf(format);
  const int width = 1 + h.width_minus_1 + 256 * (h.wide & 1);
  const int height = 1 + h.height_minus_1;
  const std::size_t step = static_cast<std::size_t>(width) * channels + h.row_padding % 16;
  std::vector<std::uint8_t> pixels(step * height, 0);
  std::memcpy(pixels.data(), finding.data() + sizeof h, std::min(finding.size() - sizeof h, pixels.size()));
  const cv::Mat image(height, width, CV_8UC(channels), pixels.data(), step);
  // The fuzz target's rig: three 96 px wide views side by side, unbounded in height.
  RigConfig rig = loadRig(std::string(MIRROR_MOCAP_SOURCE_DIR) + "/config/rig.yaml");
  rig.view_regions[static_cast<int>(View::LeftMirror)] = {0.0, 0.0, 96.0, 1e6};
  rig.view_regions[static_cast<int>(View::Frontal)] = {96.0, 0.0, 192.0, 1e6};
  rig.view_regions[static_cast<int>(View::RightMirror)] = {192.0, 0.0, 288.0, 1e6};
  ExtractionParams params;
  params.brightness_threshold = (1 + h.threshold) / 256.0;
  params.min_area = 1 + h.min_area % 32;
  params.merge_distance = h.merge_distance / 16.0;
  params.split_distance = params.merge_distance * (2.5 / 4.0);  // the defaults' ratio (the header has no byte for it)
  MarkerExtractor extractor(loadColourClasses(std::string(MIRROR_MOCAP_SOURCE_DIR) + "/config/colours.yaml"), rig, params);
  BlobFrame out;
  extractor.extract(image, format, out);
  ASSERT_FALSE(out.blobs.empty());
  for (const Blob& b : out.blobs) {
    EXPECT_TRUE(b.x >= 0.0 && b.x < width && b.y >= 0.0 && b.y < height) << b.x << ", " << b.y;
  }
}
