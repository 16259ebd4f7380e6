// CSV and TRC trajectory writers: parse the files back and compare with the frames written.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "mirror_mocap/core/trajectory_export.h"

using namespace mirror_mocap::core;

namespace {

std::vector<std::string> split(const std::string& line, char sep) {
  std::vector<std::string> out;
  std::string cell;
  std::istringstream in(line);
  while (std::getline(in, cell, sep)) out.push_back(cell);
  if (!line.empty() && line.back() == sep) out.push_back("");
  return out;
}

std::vector<std::string> lines(const std::string& path) {
  std::ifstream in(path);
  EXPECT_TRUE(in.good()) << path;
  std::vector<std::string> out;
  std::string l;
  while (std::getline(in, l)) out.push_back(l);
  return out;
}

// Three markers (ids out of order), four frames at 25 Hz; one marker lost then estimated.
std::vector<MarkerFrame> clip() {
  std::vector<MarkerFrame> frames;
  for (int fr = 0; fr < 4; ++fr) {
    MarkerFrame f;
    f.frame = static_cast<std::uint32_t>(100 + fr);
    f.stamp = 5.0 + 0.04 * fr;
    for (std::uint32_t id : {9u, 1u, 4u}) {
      MarkerState m;
      m.id = id;
      m.name = id == 4 ? "" : "mk" + std::to_string(id);
      m.position = Eigen::Vector3d(0.001 * id + 0.0001 * fr, -0.05, 0.6 + 0.01 * fr);
      m.status = MarkerStatus::Tracked;
      if (id == 1 && fr == 1) {
        m.status = MarkerStatus::Lost;
        m.position.setConstant(std::nan(""));
      }
      if (id == 1 && fr == 2) m.status = MarkerStatus::Estimated;
      f.markers.push_back(m);
    }
    frames.push_back(f);
  }
  return frames;
}

}  // namespace

TEST(ExportColumns, OrderedByIdAndNamed) {
  const MarkerColumns cols = markerColumns(clip());
  ASSERT_EQ(cols.columns.size(), 3u);
  EXPECT_EQ(cols.columns[0].name, "mk1");
  EXPECT_EQ(cols.columns[1].name, "m4");  // unnamed markers get m<id>
  EXPECT_EQ(cols.columns[2].name, "mk9");
  EXPECT_EQ(cols.indexOf(9), 2);
  EXPECT_EQ(cols.indexOf(5), -1);
  EXPECT_NEAR(estimateRate(clip()), 25.0, 1e-9);
  EXPECT_EQ(estimateRate({}), 0.0);
}

TEST(ExportCsv, OneRowAFrameInMetres) {
  const std::vector<MarkerFrame> frames = clip();
  const std::string path = ::testing::TempDir() + "/mirror_mocap_export.csv";
  writeCsv(frames, path);
  const std::vector<std::string> l = lines(path);
  ASSERT_EQ(l.size(), 2u + 4u);
  EXPECT_EQ(l[0][0], '#');
  EXPECT_EQ(l[1], "frame,time_s,mk1_x,mk1_y,mk1_z,mk1_status,m4_x,m4_y,m4_z,m4_status,mk9_x,mk9_y,mk9_z,mk9_status");
  for (int fr = 0; fr < 4; ++fr) {
    const std::vector<std::string> c = split(l[static_cast<std::size_t>(2 + fr)], ',');
    ASSERT_EQ(c.size(), 2u + 3u * 4u) << l[static_cast<std::size_t>(2 + fr)];
    EXPECT_EQ(std::stoi(c[0]), 100 + fr);
    EXPECT_NEAR(std::stod(c[1]), 5.0 + 0.04 * fr, 1e-9);
    // mk9 columns 10..13
    EXPECT_NEAR(std::stod(c[10]), 0.009 + 0.0001 * fr, 1e-9);
    EXPECT_NEAR(std::stod(c[11]), -0.05, 1e-9);
    EXPECT_NEAR(std::stod(c[12]), 0.6 + 0.01 * fr, 1e-9);
    EXPECT_EQ(c[13], "tracked");
  }
  const std::vector<std::string> lost = split(l[3], ',');
  EXPECT_EQ(lost[2], "");
  EXPECT_EQ(lost[4], "");
  EXPECT_EQ(lost[5], "lost");
  const std::vector<std::string> est = split(l[4], ',');
  EXPECT_EQ(est[5], "estimated");
  EXPECT_NEAR(std::stod(est[2]), 0.0012, 1e-9);
  std::remove(path.c_str());
}

TEST(ExportTrc, HeaderAndMillimetres) {
  const std::vector<MarkerFrame> frames = clip();
  const std::string path = ::testing::TempDir() + "/mirror_mocap_export.trc";
  writeTrc(frames, path);
  const std::vector<std::string> l = lines(path);
  ASSERT_EQ(l.size(), 6u + 4u);
  EXPECT_EQ(split(l[0], '\t').at(0), "PathFileType");
  EXPECT_EQ(split(l[0], '\t').at(3), "mirror_mocap_export.trc");
  const std::vector<std::string> keys = split(l[1], '\t');
  const std::vector<std::string> values = split(l[2], '\t');
  ASSERT_EQ(keys.size(), values.size());
  auto value = [&](const std::string& key) {
    for (std::size_t k = 0; k < keys.size(); ++k)
      if (keys[k] == key) return values[k];
    ADD_FAILURE() << "no " << key;
    return std::string();
  };
  EXPECT_NEAR(std::stod(value("DataRate")), 25.0, 1e-6);
  EXPECT_EQ(value("NumFrames"), "4");
  EXPECT_EQ(value("NumMarkers"), "3");
  EXPECT_EQ(value("Units"), "mm");
  EXPECT_EQ(value("OrigDataStartFrame"), "100");
  const std::vector<std::string> names = split(l[3], '\t');
  ASSERT_GE(names.size(), 2u + 3u * 3u - 2u);
  EXPECT_EQ(names[0], "Frame#");
  EXPECT_EQ(names[2], "mk1");
  EXPECT_EQ(names[5], "m4");
  EXPECT_EQ(names[8], "mk9");
  const std::vector<std::string> axes = split(l[4], '\t');
  EXPECT_EQ(axes[2], "X1");
  EXPECT_EQ(axes[10], "Z3");
  EXPECT_EQ(l[5], "");
  for (int fr = 0; fr < 4; ++fr) {
    const std::vector<std::string> c = split(l[static_cast<std::size_t>(6 + fr)], '\t');
    ASSERT_EQ(c.size(), 2u + 9u);
    EXPECT_EQ(std::stoi(c[0]), fr + 1);
    EXPECT_NEAR(std::stod(c[1]), 0.04 * fr, 1e-9);       // time from the first frame
    EXPECT_NEAR(std::stod(c[8]), 9.0 + 0.1 * fr, 1e-4);  // mk9 x in mm
    EXPECT_NEAR(std::stod(c[10]), 600.0 + 10.0 * fr, 1e-4);
  }
  const std::vector<std::string> lost = split(l[7], '\t');
  EXPECT_EQ(lost[2], "");
  EXPECT_EQ(lost[3], "");
  EXPECT_NEAR(std::stod(split(l[8], '\t')[2]), 1.2, 1e-4);  // estimated: position kept
  std::remove(path.c_str());
}

TEST(ExportErrors, UnwritablePathThrows) {
  EXPECT_THROW(writeCsv(clip(), "/nonexistent/dir/x.csv"), std::runtime_error);
  EXPECT_THROW(writeTrc(clip(), "/nonexistent/dir/x.trc"), std::runtime_error);
}
