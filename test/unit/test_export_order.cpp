// Exports are written in stamp order whatever order the frames were processed in (a bag whose
// record time jumps back): CSV rows, TRC rows and C3D frames; equal stamps keep their order.
#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "mirror_mocap/core/c3d.h"
#include "mirror_mocap/core/trajectory_export.h"

using namespace mirror_mocap::core;

namespace {

// Frame k: stamp 1 + k / 30, one marker at x = k mm.
MarkerFrame frameAt(std::uint32_t k, double stamp) {
  MarkerFrame f;
  f.frame = k;
  f.stamp = stamp;
  MarkerState m;
  m.id = 7;
  m.name = "m7";
  m.status = MarkerStatus::Tracked;
  m.quality = 1.0f;
  m.position = Eigen::Vector3d(0.001 * k, 0.0, 0.5);
  f.markers.push_back(m);
  return f;
}

std::vector<std::string> dataRows(const std::string& path, std::size_t header_lines) {
  std::ifstream in(path);
  std::vector<std::string> rows;
  std::size_t n = 0;
  for (std::string line; std::getline(in, line); ++n)
    if (n >= header_lines && !line.empty()) rows.push_back(line);
  return rows;
}

}  // namespace

TEST(ExportOrder, FramesAreWrittenInStampOrder) {
  // Processed in record order: the second half of the clip first, then the first half.
  std::vector<MarkerFrame> frames;
  for (std::uint32_t k = 10; k < 20; ++k) frames.push_back(frameAt(k, 1.0 + k / 30.0));
  for (std::uint32_t k = 0; k < 10; ++k) frames.push_back(frameAt(k, 1.0 + k / 30.0));
  const std::vector<std::size_t> order = stampOrder(frames);
  ASSERT_EQ(order.size(), 20u);
  for (std::size_t i = 0; i < order.size(); ++i) EXPECT_EQ(frames[order[i]].frame, i);
  EXPECT_NEAR(estimateRate(frames), 30.0, 1e-9);

  const std::string dir = ::testing::TempDir();
  writeCsv(frames, dir + "/order.csv");
  const std::vector<std::string> csv = dataRows(dir + "/order.csv", 2);
  ASSERT_EQ(csv.size(), 20u);
  for (std::size_t i = 0; i < csv.size(); ++i) EXPECT_EQ(csv[i].substr(0, csv[i].find(',')), std::to_string(i)) << csv[i];

  writeTrc(frames, dir + "/order.trc", 30.0);
  const std::vector<std::string> trc = dataRows(dir + "/order.trc", 6);
  ASSERT_EQ(trc.size(), 20u);
  for (std::size_t i = 0; i < trc.size(); ++i) {
    double t = -1.0, x = -1.0;
    int row = 0;
    ASSERT_EQ(std::sscanf(trc[i].c_str(), "%d\t%lf\t%lf", &row, &t, &x), 3) << trc[i];
    EXPECT_EQ(row, static_cast<int>(i) + 1);
    EXPECT_NEAR(t, i / 30.0, 1e-6);
    EXPECT_NEAR(x, static_cast<double>(i), 1e-3) << "TRC row " << i << " holds another frame's marker";
  }

  c3d::writeMarkers(frames, dir + "/order.c3d");
  const std::vector<MarkerFrame> back = c3d::toMarkerFrames(c3d::read(dir + "/order.c3d"));
  ASSERT_EQ(back.size(), 20u);
  for (std::size_t i = 0; i < back.size(); ++i) {
    ASSERT_EQ(back[i].markers.size(), 1u);
    EXPECT_NEAR(back[i].markers[0].position.x(), 0.001 * i, 1e-6) << "C3D frame " << i << " holds another frame";
  }
}

TEST(ExportOrder, EqualStampsKeepTheirOrderAndAreAllWritten) {
  std::vector<MarkerFrame> frames = {frameAt(5, 2.0), frameAt(3, 1.0), frameAt(4, 2.0), frameAt(1, 1.0)};
  const std::vector<std::size_t> order = stampOrder(frames);
  EXPECT_EQ(order, (std::vector<std::size_t>{1, 3, 0, 2}));
  const std::string path = ::testing::TempDir() + "/duplicates.csv";
  writeCsv(frames, path);
  const std::vector<std::string> rows = dataRows(path, 2);
  ASSERT_EQ(rows.size(), 4u);
  EXPECT_EQ(rows[0].substr(0, 2), "3,");
  EXPECT_EQ(rows[1].substr(0, 2), "1,");
  EXPECT_EQ(rows[2].substr(0, 2), "5,");
  EXPECT_EQ(rows[3].substr(0, 2), "4,");
}
