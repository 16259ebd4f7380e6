// Every YAML file of the package (config/, test/fixtures/, data/face/landmarks.yaml) and what the
// writers write must read to the same values with the package's loaders and with Python's
// yaml.safe_load (what rosparam and scripts use): the C++ loaders' values go to a JSON manifest
// that test/unit/yaml_agreement.py compares with yaml.safe_load of each file.
#include <gtest/gtest.h>

#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include "mirror_mocap/core/colour_classes.h"
#include "mirror_mocap/core/marker_layout.h"
#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/core/yaml_io.h"
#include "mirror_mocap/sim/face_model.h"

using namespace mirror_mocap;
namespace fs = std::filesystem;

namespace {

const std::string kSource = MIRROR_MOCAP_SOURCE_DIR;

std::string json(const std::string& s) {
  std::string out = "\"";
  for (const char ch : s) {
    const unsigned char c = static_cast<unsigned char>(ch);
    if (c == '"' || c == '\\') {
      out += '\\';
      out += ch;
    } else if (c < 0x20) {
      char buf[8];
      std::snprintf(buf, sizeof buf, "\\u%04x", c);
      out += buf;
    } else {
      out += ch;
    }
  }
  return out + "\"";
}

std::string json(double v) { return core::yamlDouble(v); }  // shortest round-trip digits: valid JSON
std::string jsonInt(long long v) { return std::to_string(v); }

template <typename T, typename F>
std::string jsonList(const T& values, F item) {
  std::string out = "[";
  for (const auto& v : values) out += (out.size() > 1 ? ", " : "") + item(v);
  return out + "]";
}

std::string jsonDoubles(const std::vector<double>& v) {
  return jsonList(v, [](double x) { return json(x); });
}
std::string jsonVec3(const Eigen::Vector3d& v) { return jsonDoubles({v.x(), v.y(), v.z()}); }

// A JSON object from key/value-text pairs.
std::string jsonMap(const std::vector<std::pair<std::string, std::string>>& entries) {
  std::string out = "{";
  for (const auto& [k, v] : entries) out += (out.size() > 1 ? ", " : "") + json(k) + ": " + v;
  return out + "}";
}

std::string rigValues(const core::RigConfig& rig) {
  const core::CameraModel& c = rig.camera;
  const auto mirror = [](const core::MirrorPlane& m) {
    return jsonMap({{"normal", jsonVec3(m.normal())},
                    {"distance", json(m.distance())},
                    {"centre", jsonVec3(m.centre())},
                    {"width", json(m.width())},
                    {"height", json(m.height())}});
  };
  const auto region = [&](core::View v) {
    const core::ImageRegion& g = rig.view_regions[static_cast<int>(v)];
    return jsonDoubles({g.x_min, g.y_min, g.x_max, g.y_max});
  };
  return jsonMap({{"camera", jsonMap({{"frame_id", json(rig.camera_frame)},
                                      {"width", jsonInt(c.width())},
                                      {"height", jsonInt(c.height())},
                                      {"fps", json(rig.fps)},
                                      {"K", jsonDoubles({c.K().begin(), c.K().end()})},
                                      {"distortion_model", json(std::string("plumb_bob"))},
                                      {"D", jsonDoubles({c.D().begin(), c.D().end()})}})},
                  {"mirrors", jsonMap({{"left", mirror(rig.left_mirror)}, {"right", mirror(rig.right_mirror)}})},
                  {"views", jsonMap({{"frontal", region(core::View::Frontal)},
                                     {"left", region(core::View::LeftMirror)},
                                     {"right", region(core::View::RightMirror)}})},
                  {"face_box", jsonMap({{"min", jsonVec3(rig.face_box.min)}, {"max", jsonVec3(rig.face_box.max)}})}});
}

std::string layoutValues(const core::MarkerLayout& layout) {
  return jsonMap({{"frame_id", json(layout.frame_id)}, {"markers", jsonList(layout.markers, [](const core::MarkerSpec& m) {
                                                          return jsonMap({{"id", jsonInt(m.id)},
                                                                          {"name", json(m.name)},
                                                                          {"colour", jsonInt(m.colour_class)},
                                                                          {"head", jsonInt(m.head_marker ? 1 : 0)},
                                                                          {"position", jsonVec3(m.neutral_position)}});
                                                        })}});
}

std::string coloursValues(const std::vector<core::ColourClass>& classes) {
  return jsonMap({{"classes", jsonList(classes, [](const core::ColourClass& c) {
                     return jsonMap({{"name", json(c.name)},
                                     {"samples", jsonList(c.samples, [](const Eigen::Vector3d& s) { return jsonVec3(s); })}});
                   })}});
}

std::string landmarkValues(const sim::LandmarkTable& t) {
  const auto names = [](const std::map<std::string, int>& m) {
    std::vector<std::pair<std::string, std::string>> entries;
    for (const auto& [k, v] : m) entries.emplace_back(k, jsonInt(v));
    return jsonMap(entries);
  };
  const auto ints = [](const std::vector<int>& v) { return jsonList(v, [](int x) { return jsonInt(x); }); };
  return jsonMap({{"mesh_file", json(t.mesh_file)},
                  {"mesh_units_m", json(t.mesh_units_m)},
                  {"head_centre", jsonVec3(t.head_centre)},
                  {"head_markers", jsonList(t.head_markers,
                                            [](const std::pair<std::string, int>& h) {
                                              return jsonMap({{"name", json(h.first)}, {"vertex", jsonInt(h.second)}});
                                            })},
                  {"anatomy", names(t.anatomy)},
                  {"animface", names(t.animface)},
                  {"eye_contours", ints(t.eye_contours)},
                  {"inner_lips", ints(t.inner_lips)}});
}

// The kind of a package file from its name; empty if unknown.
std::string kindOf(const std::string& path) {
  const std::string name = fs::path(path).filename().string();
  if (name.find("landmarks") != std::string::npos) return "landmarks";
  if (name.find("layout") != std::string::npos) return "layout";
  if (name.find("colours") != std::string::npos) return "colours";
  if (name.find("rig") != std::string::npos) return "rig";
  return "";
}

std::string valuesOf(const std::string& path, const std::string& kind) {
  if (kind == "rig") return rigValues(core::loadRig(path));
  if (kind == "layout") return layoutValues(core::loadLayout(path));
  if (kind == "colours") return coloursValues(core::loadColourClasses(path));
  return landmarkValues(sim::loadLandmarkTable(path));
}

struct Entry {
  std::string file, kind, values;
};

// Runs the comparison script on the entries; returns its exit status and output.
int compareWithPython(const std::vector<Entry>& entries, std::string* output) {
  const std::string manifest = ::testing::TempDir() + "/mirror_mocap_yaml_agreement_" + std::to_string(getpid()) + ".json";
  {
    std::ofstream out(manifest);
    out << jsonList(entries, [](const Entry& e) {
      return jsonMap({{"file", json(e.file)}, {"kind", json(e.kind)}, {"values", e.values}});
    });
  }
  const std::string command = "/usr/bin/python3 " + kSource + "/test/unit/yaml_agreement.py " + manifest + " 2>&1";
  FILE* pipe = popen(command.c_str(), "r");
  if (!pipe) return -1;
  char buf[4096];
  std::size_t n;
  output->clear();
  while ((n = std::fread(buf, 1, sizeof buf, pipe)) > 0) output->append(buf, n);
  const int status = pclose(pipe);
  std::remove(manifest.c_str());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

std::vector<std::string> packageYamlFiles() {
  std::vector<std::string> files{kSource + "/data/face/landmarks.yaml"};
  for (const std::string dir : {"/config", "/test/fixtures"}) {
    for (const auto& e : fs::recursive_directory_iterator(kSource + dir)) {
      const std::string p = e.path().string();
      // The OpenCV-dialect fixtures are what other readers misread, on purpose.
      if (p.find("/opencv_dialect/") != std::string::npos) continue;
      if (e.is_regular_file() && (e.path().extension() == ".yaml" || e.path().extension() == ".yml")) files.push_back(p);
    }
  }
  return files;
}

}  // namespace

TEST(YamlAgreement, PackageFilesAndWriterOutputReadTheSameInPython) {
  std::vector<Entry> entries;
  for (const std::string& file : packageYamlFiles()) {
    const std::string kind = kindOf(file);
    ASSERT_NE(kind, "") << file << ": which loader reads it? (name it *rig*, *colours*, *layout* or *landmarks*)";
    SCOPED_TRACE(file);
    ASSERT_NO_THROW(entries.push_back({file, kind, valuesOf(file, kind)}));
  }
  EXPECT_GE(entries.size(), 8u);

  // What the writers write, with strings and numbers that YAML readers are apt to read otherwise.
  const std::string dir = ::testing::TempDir() + "/mirror_mocap_yaml_agreement_" + std::to_string(getpid());
  fs::create_directories(dir);
  core::MarkerLayout layout = core::loadLayout(kSource + "/config/simulated_layout.yaml");
  const char* names[] = {"007", "yes", "null", "~", "1e5", "0x1f", "1:30", "2001-01-01", "a: b", "#c", "-", "'q'", "on"};
  for (std::size_t i = 0; i < std::size(names); ++i) layout.markers[i].name = names[i];
  layout.markers.back().id = std::numeric_limits<std::uint32_t>::max();
  // Digits a short writer would lose, and a tiny exponent (layouts lie within 1 m of the head).
  layout.markers[20].neutral_position = {1e-5, 0.1 + 0.2, -2.5e-300};
  layout.frame_id = "true";
  core::saveLayout(layout, dir + "/written_layout.yaml");
  core::RigConfig rig = core::loadRig(kSource + "/config/rig_1280x720.yaml");
  rig.camera_frame = "0";
  rig.fps = 1.0 / 3.0;
  core::saveRig(rig, dir + "/written_rig.yaml");
  auto classes = core::loadColourClasses(kSource + "/config/colours.yaml");
  classes[0].name = "no";
  core::saveColourClasses(classes, dir + "/written_colours.yaml", "a comment: with [brackets]");
  for (const std::string name : {"written_layout.yaml", "written_rig.yaml", "written_colours.yaml"}) {
    const std::string file = dir + "/" + name;
    entries.push_back({file, kindOf(file), valuesOf(file, kindOf(file))});
  }
  EXPECT_EQ(core::loadLayout(dir + "/written_layout.yaml").markers[1].name, "yes");

  std::string output;
  const int status = compareWithPython(entries, &output);
  EXPECT_EQ(status, 0) << output;
  EXPECT_NE(output.find(std::to_string(entries.size()) + " files agree"), std::string::npos) << output;
  fs::remove_all(dir);
}

// The comparison fails where the readers disagree: OpenCV-dialect files (Python cannot read the
// '%YAML:1.0' line; without it, it reads keys named "id:0"), and C++ values off by the least bit.
TEST(YamlAgreement, DisagreementsAreFound) {
  const std::string dialect = kSource + "/test/fixtures/opencv_dialect/layout.yaml";
  std::string text;
  {
    std::ifstream in(dialect);
    std::ostringstream all;
    all << in.rdbuf();
    text = all.str();
  }
  ASSERT_EQ(text.rfind("%YAML:1.0\n", 0), 0u);
  const std::string no_directive = ::testing::TempDir() + "/mirror_mocap_dialect_" + std::to_string(getpid()) + "_layout.yaml";
  std::ofstream(no_directive) << text.substr(text.find('\n') + 1);
  std::string output;
  ::testing::internal::CaptureStderr();  // the dialect warnings
  const std::vector<Entry> dialect_entries = {{dialect, "layout", valuesOf(dialect, "layout")}};
  const std::vector<Entry> flow_entries = {{no_directive, "layout", valuesOf(no_directive, "layout")}};
  ::testing::internal::GetCapturedStderr();
  EXPECT_EQ(compareWithPython(dialect_entries, &output), 1) << output;
  EXPECT_NE(output.find(dialect + ": Python cannot read it"), std::string::npos) << output;
  EXPECT_EQ(compareWithPython(flow_entries, &output), 1) << output;
  EXPECT_NE(output.find("markers.[0].id: C++ read 0, Python nothing"), std::string::npos) << output;
  std::remove(no_directive.c_str());

  const std::string file = kSource + "/config/rig.yaml";
  core::RigConfig rig = core::loadRig(file);
  rig.fps = std::nextafter(rig.fps, 100.0);
  EXPECT_EQ(compareWithPython({{file, "rig", rigValues(rig)}}, &output), 1) << output;
  EXPECT_NE(output.find("camera.fps."), std::string::npos) << output;

  const std::string landmarks = kSource + "/data/face/landmarks.yaml";
  sim::LandmarkTable table = sim::loadLandmarkTable(landmarks);
  table.anatomy["nose_tip"] += 1;
  EXPECT_EQ(compareWithPython({{landmarks, "landmarks", landmarkValues(table)}}, &output), 1) << output;
  EXPECT_NE(output.find("anatomy.nose_tip"), std::string::npos) << output;
}
