// The process tool on faulty bags: record times that jump back (header stamps in order) still give
// CSV / TRC / C3D in stamp order; a camera_info for another image size than the rig's is an error
// naming both; a malformed first camera_info is skipped (a later good one is used); a calibration
// that differs from the rig's is a warning naming both values.
#include <cv_bridge/cv_bridge.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

// The tool's run(), without its main().
#define MIRROR_MOCAP_PROCESS_NO_MAIN
#include "../../src/tools/process.cpp"

#include "mirror_mocap/sim/simulator.h"

using namespace mirror_mocap;

namespace {

const std::string kSource = MIRROR_MOCAP_SOURCE_DIR;
constexpr std::uint32_t kFrames = 16;
// The command line is tested in test_process.cpp; here Options are filled in directly.
[[maybe_unused]] const auto kCommandLine = &parse;

std::string freshDir(const std::string& name) {
  const std::string dir = ::testing::TempDir() + "/mirror_mocap_process_faults_" + name;
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

const std::vector<cv::Mat>& images() {
  static const std::vector<cv::Mat> clip = [] {
    std::vector<cv::Mat> out;
    const sim::Simulator simulator(core::loadRig(kSource + "/config/rig.yaml"), sim::SimOptions());
    for (std::uint32_t f = 0; f < kFrames; ++f) {
      cv::Mat bgr;
      simulator.render(simulator.truth(f), bgr);
      out.push_back(bgr);
    }
    return out;
  }();
  return clip;
}

double stampOf(std::uint32_t f) { return 1.0 + f / 29.97; }

// A bag of the simulated clip with header stamps in order. record_order: the order the frames are
// written in, each at a record time later than the one before, unless jump_back (then the
// record time of the second half starts before the first's). infos: camera_info messages written
// first, in order.
std::string writeBag(const std::string& path, const std::vector<std::uint32_t>& record_order, bool jump_back,
                     const std::vector<sensor_msgs::CameraInfo>& infos) {
  rosbag::Bag bag(path, rosbag::bagmode::Write);
  for (std::size_t k = 0; k < infos.size(); ++k) bag.write("/camera/camera_info", ros::Time(0.5 + 0.01 * k), infos[k]);
  for (std::size_t k = 0; k < record_order.size(); ++k) {
    const std::uint32_t f = record_order[k];
    std_msgs::Header header;
    header.stamp = ros::Time(stampOf(f));
    header.frame_id = "camera_optical_frame";
    header.seq = f;
    const sensor_msgs::ImagePtr image = cv_bridge::CvImage(header, "bgr8", images()[f]).toImageMsg();
    const double record = jump_back && k >= record_order.size() / 2 ? 1.0 + k - record_order.size() / 2 : 100.0 + k;
    bag.write("/camera/image_raw", ros::Time(record), *image);
  }
  bag.close();
  return path;
}

sensor_msgs::CameraInfo rigInfo(const std::string& rig_file = kSource + "/config/rig.yaml") {
  const core::RigConfig rig = core::loadRig(rig_file);
  return conversions::toCameraInfo(rig.camera, rig.camera_frame);
}

Options options(const std::string& bag, const std::string& dir) {
  Options o;
  o.inputs = {bag};
  o.output = dir + "/result.bag";
  o.rig = kSource + "/config/rig.yaml";
  o.colours = kSource + "/config/colours.yaml";
  o.layout = kSource + "/config/simulated_layout.yaml";
  o.progress = false;
  return o;
}

std::vector<double> csvTimes(const std::string& path) {
  std::ifstream in(path);
  std::vector<double> t;
  std::string line;
  std::getline(in, line);  // comment
  std::getline(in, line);  // header
  while (std::getline(in, line)) t.push_back(std::stod(line.substr(line.find(',') + 1)));
  return t;
}

}  // namespace

TEST(ProcessFaults, RecordTimeJumpingBackStillExportsInStampOrder) {
  const std::string dir = freshDir("record_order");
  std::vector<std::uint32_t> order;
  // Recorded as the camera gave them, but the recorder's clock jumped back half way: read by
  // record time, the second half of the clip comes first.
  for (std::uint32_t f = 0; f < kFrames; ++f) order.push_back(f);
  const std::string bag = writeBag(dir + "/clip.bag", order, true, {rigInfo()});
  Options o = options(bag, dir);
  o.csv = dir + "/m.csv";
  o.trc = dir + "/m.trc";
  o.c3d = dir + "/m.c3d";
  ASSERT_EQ(run(o), 0);
  const std::vector<double> t = csvTimes(o.csv);
  ASSERT_EQ(t.size(), kFrames);
  for (std::uint32_t f = 0; f < kFrames; ++f) EXPECT_NEAR(t[f], stampOf(f), 1e-6) << "CSV row " << f;
  // The C3D frames in the same order as the CSV rows: the same marker positions row by row.
  std::ifstream csv(o.csv);
  std::string line;
  std::getline(csv, line);
  std::getline(csv, line);
  const std::vector<core::MarkerFrame> c3d = core::c3d::toMarkerFrames(core::c3d::read(o.c3d));
  ASSERT_EQ(c3d.size(), kFrames);
  std::size_t compared = 0;
  for (std::uint32_t f = 0; f < kFrames && std::getline(csv, line); ++f) {
    // First marker column: frame,time,x,y,z,status.
    std::stringstream row(line);
    std::vector<std::string> cells;
    for (std::string cell; std::getline(row, cell, ',');) cells.push_back(cell);
    ASSERT_GE(cells.size(), 6u);
    if (cells[2].empty()) continue;
    ASSERT_FALSE(c3d[f].markers.empty());
    EXPECT_NEAR(c3d[f].markers[0].position.x(), std::stod(cells[2]), 1e-6) << "C3D frame " << f;
    ++compared;
  }
  EXPECT_GT(compared, kFrames / 2);
  // TRC times increase row by row.
  std::ifstream trc(o.trc);
  for (int i = 0; i < 6; ++i) std::getline(trc, line);
  double last = -1.0;
  std::size_t rows = 0;
  while (std::getline(trc, line)) {
    if (line.empty()) continue;
    const double time = std::stod(line.substr(line.find('\t') + 1));
    EXPECT_GT(time, last) << line;
    last = time;
    ++rows;
  }
  EXPECT_EQ(rows, kFrames);
}

TEST(ProcessFaults, CameraInfoOfAnotherSizeThanTheRigIsAnErrorNamingBoth) {
  const std::string dir = freshDir("size");
  const std::string bag = writeBag(dir + "/clip.bag", {0, 1, 2, 3}, false, {rigInfo()});
  Options o = options(bag, dir);
  o.rig = kSource + "/config/rig_1280x720.yaml";
  try {
    run(o);
    ADD_FAILURE() << "a 720x480 camera_info was accepted for a 1280x720 rig";
  } catch (const std::runtime_error& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("720x480"), std::string::npos) << what;
    EXPECT_NE(what.find("1280x720"), std::string::npos) << what;
    EXPECT_NE(what.find("rig_1280x720.yaml"), std::string::npos) << what;
  }
}

TEST(ProcessFaults, MalformedFirstCameraInfoIsSkippedAndALaterOneUsed) {
  const std::string dir = freshDir("malformed");
  sensor_msgs::CameraInfo bad = rigInfo();
  bad.K.fill(0.0);
  sensor_msgs::CameraInfo good = rigInfo();
  good.K[0] = good.K[4] = 575.0;  // a calibration of its own: 2.7 % from the rig's, a warning
  const std::string bag = writeBag(dir + "/clip.bag", {0, 1, 2, 3, 4, 5}, false, {bad, good});
  Options o = options(bag, dir);
  testing::internal::CaptureStderr();
  const int rc = run(o);
  const std::string err = testing::internal::GetCapturedStderr();
  EXPECT_EQ(rc, 0);
  EXPECT_NE(err.find("1 malformed camera_info message(s) skipped"), std::string::npos) << err;
  EXPECT_NE(err.find("K is all zero"), std::string::npos) << err;
  EXPECT_NE(err.find("warning"), std::string::npos) << err;
  EXPECT_NE(err.find("fx 575 differs from the rig's 560"), std::string::npos) << err;
  EXPECT_EQ(err.find("cx"), std::string::npos) << "cx is the rig's: no warning for it\n" << err;
  rosbag::Bag result(o.output, rosbag::bagmode::Read);
  rosbag::View markers(result, rosbag::TopicQuery(std::vector<std::string>{"/markers"}));
  EXPECT_EQ(markers.size(), 6u);
}

TEST(ProcessFaults, CameraInfoCheckNamesBothValues) {
  const core::CameraModel rig = core::loadRig(kSource + "/config/rig.yaml").camera;
  sensor_msgs::CameraInfo info = rigInfo();
  EXPECT_TRUE(conversions::checkCameraInfo(info, rig, "rig.yaml").warnings.empty());
  EXPECT_TRUE(conversions::checkCameraInfo(info, rig, "rig.yaml").usable());
  info.K[2] = 370.0;  // cx
  info.D[0] = -0.2;
  const conversions::CameraInfoCheck c = conversions::checkCameraInfo(info, rig, "rig.yaml");
  EXPECT_TRUE(c.usable());
  ASSERT_EQ(c.warnings.size(), 2u);
  EXPECT_NE(c.warnings[0].find("cx 370 differs from the rig's 359.5"), std::string::npos) << c.warnings[0];
  EXPECT_NE(c.warnings[1].find("D[0] (k1) -0.2 differs from the rig's -0.06"), std::string::npos) << c.warnings[1];
  info.width = 640;
  EXPECT_FALSE(conversions::checkCameraInfo(info, rig, "rig.yaml").usable());
  EXPECT_NE(conversions::checkCameraInfo(info, rig, "rig.yaml").size_mismatch.find("640x480 differs from the rig's 720x480"),
            std::string::npos);
  info.K.fill(0.0);
  EXPECT_FALSE(conversions::checkCameraInfo(info, rig, "rig.yaml").malformed.empty());
}
