// The YAML readers and writers (yaml_io.h): OpenCV-dialect files load with a warning, parse errors
// give the line and column, numbers are strict, and what the writers write reads back unchanged.
#include <gtest/gtest.h>

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iterator>
#include <limits>
#include <random>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "mirror_mocap/core/colour_classes.h"
#include "mirror_mocap/core/marker_layout.h"
#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/core/yaml_io.h"
#include "mirror_mocap/sim/face_model.h"

using namespace mirror_mocap::core;

namespace {

const std::string kSource = MIRROR_MOCAP_SOURCE_DIR;
const std::string kDialect = kSource + "/test/fixtures/opencv_dialect/";

std::string slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  EXPECT_TRUE(in.good()) << path;
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

std::string tempPath(const std::string& name) {
  static int counter = 0;
  return ::testing::TempDir() + "/mirror_mocap_yaml_io_" + std::to_string(getpid()) + "_" + std::to_string(counter++) + "_" +
         name;
}

std::string writeTemp(const std::string& name, const std::string& text) {
  const std::string path = tempPath(name);
  std::ofstream(path, std::ios::binary) << text;
  return path;
}

std::string replaced(std::string text, const std::string& from, const std::string& to) {
  const std::size_t pos = text.find(from);
  EXPECT_NE(pos, std::string::npos) << "'" << from << "' not in the text";
  if (pos != std::string::npos) text.replace(pos, from.size(), to);
  return text;
}

// The message of the std::runtime_error fn throws ("" and a failure when it throws none).
template <typename Fn>
std::string errorOf(Fn fn) {
  try {
    fn();
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  ADD_FAILURE() << "no error";
  return "";
}

void expectSameLayout(const MarkerLayout& a, const MarkerLayout& b) {
  EXPECT_EQ(a.frame_id, b.frame_id);
  ASSERT_EQ(a.markers.size(), b.markers.size());
  for (std::size_t i = 0; i < a.markers.size(); ++i) {
    SCOPED_TRACE("marker " + std::to_string(i));
    EXPECT_EQ(a.markers[i].id, b.markers[i].id);
    EXPECT_EQ(a.markers[i].name, b.markers[i].name);
    EXPECT_EQ(a.markers[i].colour_class, b.markers[i].colour_class);
    EXPECT_EQ(a.markers[i].head_marker, b.markers[i].head_marker);
    EXPECT_EQ(a.markers[i].neutral_position, b.markers[i].neutral_position);  // to the bit
  }
}

void expectSameRig(const RigConfig& a, const RigConfig& b) {
  EXPECT_EQ(a.camera_frame, b.camera_frame);
  EXPECT_EQ(a.fps, b.fps);
  EXPECT_EQ(a.camera.width(), b.camera.width());
  EXPECT_EQ(a.camera.height(), b.camera.height());
  EXPECT_EQ(a.camera.K(), b.camera.K());
  EXPECT_EQ(a.camera.D(), b.camera.D());
  for (const auto& [m, n] : {std::make_pair(&a.left_mirror, &b.left_mirror), std::make_pair(&a.right_mirror, &b.right_mirror)}) {
    EXPECT_EQ(m->normal(), n->normal());
    EXPECT_EQ(m->distance(), n->distance());
    EXPECT_EQ(m->centre(), n->centre());
    EXPECT_EQ(m->width(), n->width());
    EXPECT_EQ(m->height(), n->height());
  }
  for (int v = 0; v < kNumViews; ++v) {
    EXPECT_EQ(a.view_regions[v].x_min, b.view_regions[v].x_min);
    EXPECT_EQ(a.view_regions[v].y_min, b.view_regions[v].y_min);
    EXPECT_EQ(a.view_regions[v].x_max, b.view_regions[v].x_max);
    EXPECT_EQ(a.view_regions[v].y_max, b.view_regions[v].y_max);
  }
  EXPECT_EQ(a.face_box.min, b.face_box.min);
  EXPECT_EQ(a.face_box.max, b.face_box.max);
}

}  // namespace

// ---- OpenCV's dialect --------------------------------------------------------------------------

TEST(YamlOpenCvDialect, NormaliserMakesStandardYaml) {
  const NormalisedYamlText n = normaliseOpenCvYaml(
      "%YAML:1.0\n---\nmarkers:\n   - { id:0, name:\"a:b\", p:[\n       1., 2 ], q:{ r:1 } }\n# {x:1}\nurl: {u: http://x}\n");
  EXPECT_TRUE(n.opencv_directive);
  EXPECT_EQ(n.flow_key_spaces, 5);
  EXPECT_EQ(n.text,
            "\n---\nmarkers:\n   - { id: 0, name: \"a:b\", p: [\n       1., 2 ], q: { r: 1 } }\n# {x:1}\nurl: {u: http://x}\n");
  // Standard YAML is left alone ('%YAML 1.0' is a directive of YAML itself).
  const std::string standard = "%YAML 1.0\n---\na: {id: 0, b: [1, 2]}\nc: 'x:y'\nd: e:f\n";
  EXPECT_FALSE(normaliseOpenCvYaml(standard).changed());
  EXPECT_EQ(normaliseOpenCvYaml(standard).text, standard);
}

TEST(YamlOpenCvDialect, OldFilesLoadWithOneWarningEach) {
  // Copies, so that no other test has warned about the same paths yet.
  const std::string rig_path = writeTemp("old_rig.yaml", slurp(kDialect + "rig.yaml"));
  const std::string layout_path = writeTemp("old_layout.yaml", slurp(kDialect + "layout.yaml"));
  const std::string colours_path = writeTemp("old_colours.yaml", slurp(kDialect + "colours.yaml"));
  ::testing::internal::CaptureStderr();
  const RigConfig rig = loadRig(rig_path);
  const MarkerLayout layout = loadLayout(layout_path, 4, true);
  const auto colours = loadColourClasses(colours_path);
  loadRig(rig_path);  // the second time: no warning
  loadLayout(layout_path);
  const std::string err = ::testing::internal::GetCapturedStderr();
  // One line per file, naming it and the rewriting tool.
  std::istringstream lines(err);
  std::string line;
  int count = 0;
  for (const std::string& path : {rig_path, layout_path, colours_path}) {
    ASSERT_TRUE(std::getline(lines, line)) << err;
    ++count;
    EXPECT_NE(line.find("'" + path + "'"), std::string::npos) << line;
    EXPECT_NE(line.find("rosrun mirror_mocap convert_config " + path + " NEW"), std::string::npos) << line;
    EXPECT_NE(line.find("OpenCV"), std::string::npos) << line;
  }
  EXPECT_FALSE(std::getline(lines, line)) << "more warnings than files: " << err;
  EXPECT_EQ(count, 3);
  // The values are OpenCV's: the same as those of the files rewritten in standard YAML.
  expectSameRig(rig, loadRig(kSource + "/test/fixtures/blender_jaw/rig.yaml"));
  expectSameLayout(layout, loadLayout(kSource + "/test/fixtures/blender_jaw/layout.yaml"));
  const auto standard =
      loadColourClasses(writeTemp("new_colours.yaml",
                                  "classes:\n  - {name: pink, samples: [[0.749, 0.284, 0.599], [0.738, 0.315, 0.597]]}\n"
                                  "  - {name: cyan_green, samples: [[0.233, 0.778, 0.583]]}\n"));
  ASSERT_EQ(colours.size(), standard.size());
  for (std::size_t c = 0; c < colours.size(); ++c) {
    EXPECT_EQ(colours[c].name, standard[c].name);
    EXPECT_EQ(colours[c].samples, standard[c].samples);
  }
  // Standard files give no warning.
  ::testing::internal::CaptureStderr();
  loadRig(kSource + "/config/rig.yaml");
  loadColourClasses(kSource + "/config/colours.yaml");
  loadLayout(kSource + "/config/simulated_layout.yaml");
  EXPECT_EQ(::testing::internal::GetCapturedStderr(), "");
}

TEST(YamlOpenCvDialect, ErrorColumnsAreThoseOfTheOriginalText) {
  const std::string path =
      writeTemp("old_bad.yaml", "%YAML:1.0\n---\nmarkers:\n  - { id:0, name:m0, colour:x, head:0, position:[1.0, 2.0, 3.0] }\n");
  ::testing::internal::CaptureStderr();
  const std::string what = errorOf([&] { loadLayout(path); });
  EXPECT_NE(::testing::internal::GetCapturedStderr().find("convert_config"), std::string::npos);
  EXPECT_NE(what.find("layout '" + path + "': markers[0].colour: not an integer in 0..253 ('x') (line 4, column 29)"),
            std::string::npos)
      << what;
}

// ---- parse errors ------------------------------------------------------------------------------

TEST(YamlErrors, ParseErrorsNameFileLineAndColumn) {
  const std::string rig = slurp(kSource + "/config/rig.yaml");
  // An unclosed flow sequence on the K line: the error is where the next key breaks it.
  const std::string unclosed = replaced(rig, "0.0, 0.0, 1.0]\n", "0.0, 0.0, 1.0\n");
  const std::string path = writeTemp("rig_unclosed.yaml", unclosed);
  const std::size_t at = unclosed.find("  distortion_model:");
  const long line = std::count(unclosed.begin(), unclosed.begin() + static_cast<long>(at), '\n') + 1;
  const std::string what = errorOf([&] { loadRig(path); });
  EXPECT_EQ(what, "rig file '" + path + "': line " + std::to_string(line) +
                      ", column 19: not valid YAML: end of sequence flow not found");
  // A dedent that matches no block: yaml-cpp's mark, 1-based.
  const std::string bad_indent = writeTemp("colours_indent.yaml", "classes:\n  - name: a\n    samples:\n   x: 1\n");
  const std::string msg = errorOf([&] { loadColourClasses(bad_indent); });
  EXPECT_NE(msg.find("colours file '" + bad_indent + "': line 4, column 4: not valid YAML"), std::string::npos) << msg;
  // Key errors carry the value's place.
  const std::string fps = writeTemp("rig_fps.yaml", replaced(rig, "fps: 29.97", "fps: fast"));
  const std::string fps_msg = errorOf([&] { loadRig(fps); });
  EXPECT_NE(fps_msg.find("rig file '" + fps + "': camera.fps: not a number ('fast'"), std::string::npos) << fps_msg;
  EXPECT_NE(fps_msg.find("(line 8, column 8)"), std::string::npos) << fps_msg;
  // Duplicate keys (other readers keep the last, yaml-cpp the first) and several documents.
  const std::string dup = writeTemp("rig_dup.yaml", replaced(rig, "  fps: 29.97\n", "  fps: 29.97\n  fps: 30.0\n"));
  EXPECT_NE(errorOf([&] { loadRig(dup); }).find("camera.fps: duplicate key (line 9, column 3)"), std::string::npos);
  const std::string docs = writeTemp("rig_docs.yaml", rig + "---\n" + rig);
  EXPECT_NE(errorOf([&] { loadRig(docs); }).find("several YAML documents"), std::string::npos);
  EXPECT_NE(errorOf([&] { loadRig(writeTemp("empty.yaml", "# nothing\n")); }).find("file: empty"), std::string::npos);
  EXPECT_NE(errorOf([&] { loadRig("/nonexistent/rig.yaml"); }).find("rig file '/nonexistent/rig.yaml': file: cannot be opened"),
            std::string::npos);
}

// ---- strict values -------------------------------------------------------------------------------

TEST(YamlErrors, NumbersAreStrict) {
  const std::string rig = slurp(kSource + "/config/rig.yaml");
  for (const std::string bad : {"0.0.27", "fast", "1e999", "1.0e+999", "yes", "1e5", "\"29.97\"", "010", ".inf", "-.5", "[29.97]",
                                "0x1d", "29,97", "1_000.0", "!!float 29.97"}) {
    SCOPED_TRACE(bad);
    const std::string path = writeTemp("rig_fps.yaml", replaced(rig, "fps: 29.97", "fps: " + bad));
    const std::string what = errorOf([&] { loadRig(path); });
    EXPECT_EQ(what.rfind("rig file '" + path + "': camera.fps: ", 0), 0u) << what;
  }
  for (const std::string good : {"29.97", "+29.97", "2.997e+1", "2997.0e-2", "30", "30."}) {
    SCOPED_TRACE(good);
    const std::string path = writeTemp("rig_fps.yaml", replaced(rig, "fps: 29.97", "fps: " + good));
    EXPECT_NEAR(loadRig(path).fps, 29.97, 0.04);
  }
  // Integers: whole, in range, never wrapped.
  for (const std::string bad : {"720.0", "720.5", "0", "-720", "4294968016", "99999999999999999999", "7.2e+2"}) {
    SCOPED_TRACE(bad);
    const std::string path = writeTemp("rig_width.yaml", replaced(rig, "width: 720", "width: " + bad));
    const std::string what = errorOf([&] { loadRig(path); });
    EXPECT_EQ(what.rfind("rig file '" + path + "': camera.width: not an integer in 1..32768", 0), 0u) << what;
  }
}

TEST(YamlErrors, LayoutIntegersAndStringsAreStrict) {
  const std::string head = "frame_id: head\nmarkers:\n";
  const std::string rest = "  - {id: 1, name: b, colour: 1, head: 1, position: [0.1, 0.2, 0.3]}\n";
  const auto expectError = [&](const std::string& marker, const std::string& part, int max_classes = 4) {
    SCOPED_TRACE(marker);
    const std::string path = writeTemp("layout_bad.yaml", head + "  - " + marker + "\n" + rest);
    const std::string what = errorOf([&] { loadLayout(path, max_classes); });
    EXPECT_EQ(what.rfind("layout '" + path + "': ", 0), 0u) << what;
    EXPECT_NE(what.find(part), std::string::npos) << what;
  };
  expectError("{id: 4294967296, name: a, colour: 0, head: 0, position: [0.0, 0.0, 0.0]}",
              "markers[0].id: not an integer in 0..4294967295 ('4294967296')");
  expectError("{id: -1, name: a, colour: 0, head: 0, position: [0.0, 0.0, 0.0]}", "markers[0].id: not an integer");
  expectError("{id: 1.5, name: a, colour: 0, head: 0, position: [0.0, 0.0, 0.0]}", "markers[0].id: not an integer");
  expectError("{id: 0, name: a, colour: 256, head: 0, position: [0.0, 0.0, 0.0]}", "markers[0].colour: not an integer in 0..253");
  expectError("{id: 0, name: a, colour: 4, head: 0, position: [0.0, 0.0, 0.0]}",
              "markers[0].colour: class 4 is not defined (the colour classes are 0..3)");
  expectError("{id: 0, name: a, colour: 0, head: 2, position: [0.0, 0.0, 0.0]}", "markers[0].head: not an integer in 0..1");
  expectError("{id: 0, name: yes, colour: 0, head: 0, position: [0.0, 0.0, 0.0]}", "markers[0].name: not a string");
  expectError("{id: 0, name: 007, colour: 0, head: 0, position: [0.0, 0.0, 0.0]}", "markers[0].name: not a string");
  expectError("{id: 0, name: a, colour: 0, head: 0, position: [0.0, .nan, 0.0]}", "markers[0].position[1]: not finite");
  expectError("{id: 0, name: a, colour: 0, head: 0, position: [0.0, 0.0]}", "markers[0].position: expected 3 numbers");
  expectError("{id: 0, name: a, colour: 0, head: 0, size: 3, position: [0.0, 0.0, 0.0]}", "unknown key 'size'");
  expectError("{id: 1, name: a, colour: 0, head: 0, position: [0.0, 0.0, 0.0]}", "duplicate id");
  // Quoted, such names are strings.
  const std::string path = writeTemp("layout_quoted.yaml",
                                     head + "  - {id: 0, name: \"007\", colour: 0, head: 0, position: [0.0, 0.0, 0.0]}\n" + rest);
  EXPECT_EQ(loadLayout(path).markers[0].name, "007");
}

// ---- writing -----------------------------------------------------------------------------------

TEST(YamlWrite, DoublesReadBackToTheBit) {
  std::mt19937_64 rng(7);
  std::vector<double> values = {0.0,
                                -0.0,
                                1.0,
                                0.1,
                                1e-5,
                                560.0,
                                1e16,
                                1e22,
                                2.5e-300,
                                1.7976931348623157e308,
                                std::numeric_limits<double>::min(),
                                -0.044946438824250236};
  for (int i = 0; i < 2000; ++i) {
    std::uint64_t bits = rng();
    double v;
    std::memcpy(&v, &bits, sizeof v);
    if (std::isfinite(v) && std::fpclassify(v) != FP_SUBNORMAL) values.push_back(v);
  }
  std::uniform_real_distribution<double> metres(-1.0, 1.0);
  for (int i = 0; i < 2000; ++i) values.push_back(metres(rng));
  for (const double v : values) {
    const std::string s = yamlDouble(v);
    ASSERT_NE(s.find('.'), std::string::npos) << s;  // a float to YAML 1.1 readers too
    EXPECT_EQ(std::strtod(s.c_str(), nullptr), v) << s;
  }
  // Read through the layout reader: the values a layout may hold (within 1 m of the head origin).
  std::vector<double> positions;
  for (const double v : values) {
    if (std::abs(v) <= 0.5) positions.push_back(v);
  }
  MarkerLayout layout;
  for (std::size_t i = 0; i + 2 < positions.size(); i += 3) {
    MarkerSpec m;
    m.id = static_cast<std::uint32_t>(i);
    m.name = "m" + std::to_string(i);
    m.neutral_position = {positions[i], positions[i + 1], positions[i + 2]};
    layout.markers.push_back(m);
  }
  ASSERT_GT(layout.markers.size(), 600u);
  const std::string path = tempPath("layout_doubles.yaml");
  saveLayout(layout, path);
  expectSameLayout(loadLayout(path), layout);
}

TEST(YamlWrite, RoundTripsGiveTheSameValues) {
  // Layouts: every field to the bit, names that YAML would not read as strings unquoted included.
  MarkerLayout layout = loadLayout(kSource + "/config/simulated_layout.yaml");
  layout.markers[0].name = "007";
  layout.markers[1].name = "yes";
  layout.markers[2].name = "null";
  layout.markers[3].name = "a: b # c";
  layout.markers[4].id = std::numeric_limits<std::uint32_t>::max();
  const std::string layout_path = tempPath("layout.yaml");
  saveLayout(layout, layout_path);
  expectSameLayout(loadLayout(layout_path), layout);
  const std::string layout_text = slurp(layout_path);
  EXPECT_NE(
      layout_text.find("\n  - {id: 5, name: m005, colour: 2, head: 0, position: [0.05039453054435078, 0.019391294145642373, "
                       "-0.06682054815427672]}\n"),
      std::string::npos)
      << "one marker per line, in flow style";

  // Rigs: the writer writes what the loader made of the file; reading that back and writing it
  // again gives the same text, and the values equal those of the first read.
  for (const std::string name : {"/config/rig.yaml", "/config/rig_1280x720.yaml", "/test/fixtures/blender_jaw/rig.yaml"}) {
    SCOPED_TRACE(name);
    const RigConfig rig = loadRig(kSource + name);
    const std::string once = tempPath("rig_once.yaml"), twice = tempPath("rig_twice.yaml");
    saveRig(rig, once);
    const RigConfig back = loadRig(once);
    EXPECT_EQ(back.camera.K(), rig.camera.K());
    EXPECT_EQ(back.camera.D(), rig.camera.D());
    EXPECT_EQ(back.fps, rig.fps);
    EXPECT_EQ(back.face_box.min, rig.face_box.min);
    EXPECT_LT((back.left_mirror.normal() - rig.left_mirror.normal()).norm(), 1e-15);
    EXPECT_NEAR(back.left_mirror.distance(), rig.left_mirror.distance(), 1e-15);
    saveRig(back, twice);
    EXPECT_EQ(slurp(twice), slurp(once));
  }

  // Colour classes: full precision (samples are normalised on load, so to within an ulp or so).
  const auto classes = loadColourClasses(kSource + "/test/fixtures/blender_jaw/colours.yaml");
  const std::string colours_path = tempPath("colours.yaml");
  saveColourClasses(classes, colours_path, "a comment\nof two lines");
  const std::string colours_text = slurp(colours_path);
  EXPECT_EQ(colours_text.rfind("# a comment\n# of two lines\n", 0), 0u) << colours_text;
  const auto back = loadColourClasses(colours_path);
  ASSERT_EQ(back.size(), classes.size());
  for (std::size_t c = 0; c < classes.size(); ++c) {
    EXPECT_EQ(back[c].name, classes[c].name);
    ASSERT_EQ(back[c].samples.size(), classes[c].samples.size());
    for (std::size_t s = 0; s < classes[c].samples.size(); ++s)
      EXPECT_LT((back[c].samples[s] - classes[c].samples[s]).norm(), 1e-15);
  }
}

TEST(YamlWrite, WritersReplaceTheFileWhole) {
  const std::string path = tempPath("replaced.yaml");
  std::ofstream(path) << "old text that is much longer than nothing at all\n";
  MarkerLayout layout;
  layout.markers.resize(1);
  saveLayout(layout, path);
  EXPECT_EQ(slurp(path), "frame_id: head\nmarkers:\n  - {id: 0, name: \"\", colour: 0, head: 0, position: [0.0, 0.0, 0.0]}\n");
  EXPECT_THROW(saveLayout(layout, "/nonexistent/dir/layout.yaml"), std::runtime_error);
}

TEST(YamlRead, LandmarkTableOfTheFaceModel) {
  const mirror_mocap::sim::LandmarkTable t = mirror_mocap::sim::loadLandmarkTable(kSource + "/data/face/landmarks.yaml");
  EXPECT_EQ(t.mesh_file, "canonical_face_model.obj");
  EXPECT_EQ(t.mesh_units_m, 0.01);
  EXPECT_EQ(t.head_centre, Eigen::Vector3d(0.0, 0.5, -3.5));
  ASSERT_EQ(t.head_markers.size(), 7u);
  EXPECT_EQ(t.head_markers[0], std::make_pair(std::string("head_nasion"), 168));
  EXPECT_EQ(t.anatomy.at("nose_tip"), 1);
  EXPECT_EQ(t.animface.at("Chin_L2"), 364);
  const std::string bad =
      writeTemp("landmarks.yaml", replaced(slurp(kSource + "/data/face/landmarks.yaml"), "nose_tip: 1\n", "nose_tip: 1.5\n"));
  EXPECT_NE(errorOf([&] {
              mirror_mocap::sim::loadLandmarkTable(bad);
            }).find("landmark table '" + bad + "': anatomy.nose_tip: not an integer"),
            std::string::npos);
}

// ---- ranges at load time -----------------------------------------------------------------------
// Every number a configuration file gives is checked at load time against what it can mean, and
// the error names the file, the key and the value as written: colour classes past those defined,
// booleans that are not true or false, ids past 32 bits or negative, image sizes, focal lengths,
// the principal point, distortion that folds the image, frame rates, distances; colour samples
// that cannot be normalised. A UTF-8 byte order mark is read as YAML allows; UTF-16 is named.

namespace {

template <typename Load>
void expectError(Load load, const std::string& path, const std::vector<std::string>& parts) {
  try {
    load(path);
    ADD_FAILURE() << "accepted; expected an error naming " << parts.front();
  } catch (const std::runtime_error& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("'" + path + "'"), std::string::npos) << what;
    for (const std::string& p : parts) EXPECT_NE(what.find(p), std::string::npos) << "'" << p << "' not in: " << what;
  }
}

const std::string& rigText() {
  static const std::string text = slurp(kSource + "/config/rig.yaml");
  return text;
}

void expectRigError(const std::string& from, const std::string& to, const std::vector<std::string>& parts) {
  SCOPED_TRACE(to);
  expectError([](const std::string& p) { loadRig(p); }, writeTemp("rig.yaml", replaced(rigText(), from, to)), parts);
}

const std::string kLayoutHead = "frame_id: head\nmarkers:\n";
const std::string kLayoutRest = "  - {id: 1, name: b, colour: 1, head: 1, position: [0.1, 0.2, 0.3]}\n";

std::string layoutFile(const std::string& marker) {
  return writeTemp("layout.yaml", kLayoutHead + "  - " + marker + "\n" + kLayoutRest);
}

}  // namespace

TEST(LoadRanges, ColourClassesPastThoseDefinedAreErrors) {
  for (const std::string colour : {"4", "5", "253", "254", "256", "257", "-1", "1.0"}) {
    SCOPED_TRACE(colour);
    const std::string path = layoutFile("{id: 0, name: a, colour: " + colour + ", head: 0, position: [0.0, 0.0, 0.0]}");
    expectError([](const std::string& p) { loadLayout(p, 4); }, path, {"markers[0].colour", colour});
  }
  // Within the classes: read as written, never wrapped.
  const std::string path = layoutFile("{id: 0, name: a, colour: 3, head: 0, position: [0.0, 0.0, 0.0]}");
  EXPECT_EQ(loadLayout(path, 4).markers[0].colour_class, 3);
  // Without a colours file the bound is the classifier's 254 classes.
  EXPECT_EQ(loadLayout(layoutFile("{id: 0, name: a, colour: 253, head: 0, position: [0.0, 0.0, 0.0]}")).markers[0].colour_class,
            253);
}

TEST(LoadRanges, HeadIsTrueOrFalseOrOneOrZero) {
  for (const auto& [text, value] : std::vector<std::pair<std::string, bool>>{
           {"true", true}, {"True", true}, {"false", false}, {"FALSE", false}, {"1", true}, {"0", false}}) {
    SCOPED_TRACE(text);
    const std::string path = layoutFile("{id: 0, name: a, colour: 0, head: " + text + ", position: [0.0, 0.0, 0.0]}");
    EXPECT_EQ(loadLayout(path).markers[0].head_marker, value);
  }
  // YAML 1.1's other words are booleans to some readers and strings to others: an error, not "no".
  for (const std::string bad : {"yes", "no", "on", "off", "y", "Y", "N"}) {
    SCOPED_TRACE(bad);
    const std::string path = layoutFile("{id: 0, name: a, colour: 0, head: " + bad + ", position: [0.0, 0.0, 0.0]}");
    expectError([](const std::string& p) { loadLayout(p); }, path, {"markers[0].head", "'" + bad + "'", "true or false"});
  }
  for (const std::string bad : {"2", "-1", "\"true\"", "maybe", "[1]"}) {
    SCOPED_TRACE(bad);
    const std::string path = layoutFile("{id: 0, name: a, colour: 0, head: " + bad + ", position: [0.0, 0.0, 0.0]}");
    expectError([](const std::string& p) { loadLayout(p); }, path, {"markers[0].head"});
  }
}

TEST(LoadRanges, IdsPast32BitsOrNegativeNameTheirMarker) {
  for (const std::string id : {"4294967296", "4294967297", "18446744073709551616", "-1", "-4294967295"}) {
    SCOPED_TRACE(id);
    // The marker with the bad id is the second: the error names it, not the one it would wrap onto.
    const std::string path = writeTemp("layout.yaml", kLayoutHead + kLayoutRest + "  - {id: " + id +
                                                          ", name: c, colour: 0, head: 0, position: [0.0, 0.0, 0.0]}\n");
    expectError([](const std::string& p) { loadLayout(p); }, path, {"markers[1].id", id});
  }
}

TEST(LoadRanges, CameraNumbersAreCheckedWithTheirValue) {
  // Image sizes: whole numbers up to 32768, never wrapped ("1e12" is no integer; 1000000000000 is too large).
  expectRigError("width: 720", "width: 1e12", {"camera.width", "1e12"});
  expectRigError("width: 720", "width: 1000000000000", {"camera.width", "1000000000000", "1..32768"});
  expectRigError("height: 480", "height: 40000", {"camera.height", "40000"});
  expectRigError("fps: 29.97", "fps: 0", {"camera.fps", "0 is out of range"});
  expectRigError("fps: 29.97", "fps: 1000000.0", {"camera.fps", "1000000.0 is out of range"});
  // K = [fx s cx; 0 fy cy; 0 0 1]
  const std::string k = "K: [560.0, 0.0, 359.5, 0.0, 560.0, 239.5, 0.0, 0.0, 1.0]";
  expectRigError(k, "K: [0.0, 0.0, 359.5, 0.0, 560.0, 239.5, 0.0, 0.0, 1.0]", {"camera.K[0] (fx)", "0.0 is out of range"});
  expectRigError(k, "K: [1.0e+12, 0.0, 359.5, 0.0, 560.0, 239.5, 0.0, 0.0, 1.0]", {"camera.K[0] (fx)", "1.0e+12"});
  expectRigError(k, "K: [560.0, 0.0, 359.5, 0.0, -560.0, 239.5, 0.0, 0.0, 1.0]", {"camera.K[4] (fy)", "-560.0"});
  expectRigError(k, "K: [560.0, 0.0, 900.0, 0.0, 560.0, 239.5, 0.0, 0.0, 1.0]", {"camera.K[2] (cx)", "900.0", "0..720"});
  expectRigError(k, "K: [560.0, 0.0, 359.5, 0.0, 560.0, -1.0, 0.0, 0.0, 1.0]", {"camera.K[5] (cy)", "-1.0"});
  expectRigError(k, "K: [560.0, 0.0, 359.5, 0.0, 560.0, 239.5, 0.0, 0.0, 2.0]", {"camera.K[8]", "2.0"});
  // Distortion: bounded, and the image may not fold over itself.
  const std::string d = rigText().substr(rigText().find("D: ["));
  const std::string d_line = d.substr(0, d.find('\n'));
  expectRigError(d_line, "D: [-0.06, 0.02, 0.0, 0.0, 5000.0]", {"camera.D[4] (k3)", "5000.0"});
  expectRigError(d_line, "D: [-0.06, 0.02, 2.0, 0.0, 0.0]", {"camera.D[2] (p1)", "2.0"});
  expectRigError(d_line, "D: [-2.0, 0.0, 0.0, 0.0, 0.0]", {"camera.D", "folds back", "720x480"});
  expectRigError(d_line, "D: [0.0, 0.0, 0.0, 0.0, -50.0]", {"camera.D", "folds back"});
}

TEST(LoadRanges, RigDistancesAreCheckedWithTheirValue) {
  expectRigError("min: [-0.15, -0.18, 0.38]", "min: [-0.15, -0.18, 1.0e+18]", {"face_box.min[2]", "1.0e+18", "out of range"});
  expectRigError("width: 0.22", "width: 0.0", {"mirrors.left.width", "0.0 is out of range"});
  expectRigError("distance: 0.19495151071131417", "distance: 1.0e+300", {"mirrors.left.distance", "1.0e+300"});
}

TEST(LoadRanges, ColourSamplesThatCannotBeNormalisedNameFileAndKey) {
  const std::string head = "classes:\n  - name: red\n    samples: [[1.0, 0.0, 0.0]]\n  - name: green\n    samples:\n";
  const auto load = [](const std::string& p) { loadColourClasses(p); };
  expectError(load, writeTemp("colours.yaml", head + "      - [0.0, 1.0, 0.0]\n      - [1.0e-200, 0.0, 0.0]\n"),
              {"classes[1].samples[1]", "cannot be normalised", "green"});
  expectError(load, writeTemp("colours.yaml", head + "      - [1.0e+300, 1.0e+300, 0.0]\n"),
              {"classes[1].samples[0][0]", "1.0e+300", "out of range"});
  expectError(load, writeTemp("colours.yaml", head + "      - [0.0, -0.5, 0.0]\n"), {"classes[1].samples[0][1]", "-0.5"});
  // A colours file written from classes that are not unit colours names the file, the class and the sample.
  std::vector<ColourClass> classes(1);
  classes[0].name = "red";
  classes[0].samples = {Eigen::Vector3d(1, 0, 0), Eigen::Vector3d(0, 0, 0)};
  const std::string out = writeTemp("written.yaml", "");
  try {
    saveColourClasses(classes, out);
    ADD_FAILURE() << "written";
  } catch (const std::invalid_argument& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find(out), std::string::npos) << what;
    EXPECT_NE(what.find("'red' (classes[0]): samples[1]"), std::string::npos) << what;
  }
}

TEST(LoadRanges, AUtf8ByteOrderMarkIsReadAndUtf16IsNamed) {
  const std::string bom = "\xEF\xBB\xBF";
  const RigConfig with_bom = loadRig(writeTemp("rig_bom.yaml", bom + rigText()));
  const RigConfig without = loadRig(kSource + "/config/rig.yaml");
  EXPECT_EQ(with_bom.camera.width(), without.camera.width());
  EXPECT_EQ(with_bom.fps, without.fps);
  const MarkerLayout layout = loadLayout(writeTemp("layout_bom.yaml", bom + kLayoutHead + kLayoutRest));
  EXPECT_EQ(layout.markers.size(), 1u);
  // Errors after a byte order mark keep the line and column the user sees.
  expectError([](const std::string& p) { loadRig(p); },
              writeTemp("rig_bom_bad.yaml", bom + replaced(rigText(), "fps: 29.97", "fps: fast")), {"camera.fps", "column"});
  std::string utf16 = "\xFF\xFE";
  for (const char c : std::string("classes: []\n")) utf16 += std::string(1, c) + '\0';
  expectError([](const std::string& p) { loadColourClasses(p); }, writeTemp("utf16.yaml", utf16), {"UTF-16", "UTF-8"});
}
