// The tools on hostile command lines and broken inputs, run as the built programs: nothing a run
// reads is ever overwritten (an output that is an input, also under another name, through a
// symbolic link or a hard link, is refused with status 2 and the input keeps its size and
// content); a write error (a full disk, /dev/full; a folder that does not exist) is status 1 with
// the file and the reason, never an abort, and leaves neither a half-written file nor a stray
// result; a run that processed nothing or lost the head in every frame is status 3 with the
// counts; a cut-off bag is named with the hint to reindex it; a zero stamp names the frame and
// the topic.
#include <gtest/gtest.h>

#include <cv_bridge/cv_bridge.h>
#include <rosbag/bag.h>
#include <sensor_msgs/Image.h>

#include <filesystem>
#include <fstream>
#include <functional>
#include <string>
#include <vector>

#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/ros/conversions.h"
#include "tool_runner.h"

namespace fs = std::filesystem;
using tool_test::Outcome;
using tool_test::runTool;
using tool_test::slurp;

namespace {

const std::string kSource = MIRROR_MOCAP_SOURCE_DIR;

bool has(const std::string& text, const std::string& part) { return text.find(part) != std::string::npos; }

std::string freshDir(const std::string& name) {
  const std::string dir = ::testing::TempDir() + "/mirror_mocap_output_safety_" + name;
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

// A file's size and content, to show that a run left it as it was.
struct Fingerprint {
  std::uintmax_t size = 0;
  std::size_t hash = 0;
  bool operator==(const Fingerprint& o) const { return size == o.size && hash == o.hash; }
};
Fingerprint fingerprint(const std::string& path) { return {fs::file_size(path), std::hash<std::string>()(slurp(path))}; }

// The files of a folder whose names show a temporary output left behind.
std::vector<std::string> leftovers(const std::string& dir) {
  std::vector<std::string> out;
  for (const auto& entry : fs::directory_iterator(dir)) {
    if (entry.path().filename().string().find(".tmp-") != std::string::npos) out.push_back(entry.path().string());
  }
  return out;
}

// A short simulated clip (with its layout beside it), made once by the simulate tool.
const std::string& clipDir() {
  static const std::string dir = [] {
    const std::string d = freshDir("clip");
    const Outcome o = runTool("simulate", "--out " + d + "/clip.bag --frames 6 --quiet");
    EXPECT_EQ(o.status, 0) << o.err;
    return d;
  }();
  return dir;
}

// Expects status 2 naming both files, the input unchanged and no temporary file left.
void expectRefused(const std::string& tool, const std::string& args, const std::string& input,
                   const std::vector<std::string>& named) {
  const Fingerprint before = fingerprint(input);
  const Outcome o = runTool(tool, args);
  EXPECT_EQ(o.status, 2) << tool << " " << args << "\n" << o.err;
  EXPECT_TRUE(has(o.err, "the same file as")) << o.err;
  for (const std::string& n : named) EXPECT_TRUE(has(o.err, n)) << "'" << n << "' not in: " << o.err;
  EXPECT_TRUE(fingerprint(input) == before) << input << " changed";
  EXPECT_TRUE(leftovers(fs::path(input).parent_path().string()).empty());
}

// A bag of `count` images on /camera/image_raw (BGR, the rig's size) from `make`.
void writeImageBag(const std::string& path, int count, const std::function<sensor_msgs::ImagePtr(int)>& make) {
  rosbag::Bag bag(path, rosbag::bagmode::Write);
  for (int f = 0; f < count; ++f) bag.write("/camera/image_raw", ros::Time(10.0 + f), *make(f));
  bag.close();
}

sensor_msgs::ImagePtr image(const std::string& encoding, int type, double stamp) {
  const mirror_mocap::core::RigConfig rig = mirror_mocap::core::loadRig(kSource + "/config/rig.yaml");
  std_msgs::Header header;
  header.stamp = ros::Time(stamp);
  header.frame_id = rig.camera_frame;
  return cv_bridge::CvImage(header, encoding, cv::Mat::zeros(rig.camera.height(), rig.camera.width(), type)).toImageMsg();
}

}  // namespace

TEST(OutputSafety, ProcessRefusesAnOutputThatIsTheInput) {
  const std::string dir = clipDir();
  const std::string clip = dir + "/clip.bag";
  const std::string quiet = " --no-progress";
  expectRefused("process", clip + " --out " + clip + quiet, clip, {"--out", clip});
  expectRefused("process", clip + " --out " + dir + "/r.bag --csv " + clip + quiet, clip, {"--csv"});
  expectRefused("process", clip + " --out " + dir + "/r.bag --timings " + dir + "/./clip.bag" + quiet, clip, {"--timings"});
  // Under another name: a symbolic link and a hard link to the clip.
  fs::remove(dir + "/link.bag");
  fs::create_symlink(clip, dir + "/link.bag");
  expectRefused("process", clip + " --out " + dir + "/link.bag" + quiet, clip, {"link.bag"});
  fs::remove(dir + "/hard.bag");
  fs::create_hard_link(clip, dir + "/hard.bag");
  expectRefused("process", clip + " --out " + dir + "/r.bag --c3d " + dir + "/hard.bag" + quiet, clip, {"hard.bag"});
  // The configuration files are inputs too, and two outputs may not be one file.
  const std::string rig = dir + "/rig.yaml";
  fs::copy_file(kSource + "/config/rig.yaml", rig, fs::copy_options::overwrite_existing);
  expectRefused("process", clip + " --rig " + rig + " --out " + dir + "/r.bag --trc " + rig + quiet, rig, {"--rig"});
  const Outcome twice =
      runTool("process", clip + " --out " + dir + "/r.bag --csv " + dir + "/m.txt --trc " + dir + "/m.txt" + quiet);
  EXPECT_EQ(twice.status, 2) << twice.err;
  EXPECT_TRUE(has(twice.err, "--trc") && has(twice.err, "--csv")) << twice.err;
  EXPECT_FALSE(fs::exists(dir + "/r.bag"));
  EXPECT_FALSE(fs::exists(dir + "/m.txt"));
}

TEST(OutputSafety, OtherToolsRefuseAnOutputThatIsAnInput) {
  const std::string dir = clipDir();
  const std::string rig = dir + "/rig_copy.yaml";
  fs::copy_file(kSource + "/config/rig.yaml", rig, fs::copy_options::overwrite_existing);
  fs::remove(dir + "/rig_hard.yaml");
  fs::create_hard_link(rig, dir + "/rig_hard.yaml");
  expectRefused("convert_config", rig + " " + dir + "/rig_hard.yaml", rig, {"NEW", "OLD"});
  expectRefused("simulate", "--out " + dir + "/s.bag --rig " + rig + " --layout-out " + rig + " --quiet", rig,
                {"--layout-out", "--rig"});
  expectRefused(
      "calibrate_mirrors",
      "pairs --rig " + rig + " --mirror left --pairs " + dir + "/none.txt --known 0 1 0.01 --out " + dir + "/rig_hard.yaml", rig,
      {"--out", "--rig"});
  const std::string colours = dir + "/colours_copy.yaml";
  fs::copy_file(kSource + "/config/colours.yaml", colours, fs::copy_options::overwrite_existing);
  expectRefused("train_colours", "--bag " + dir + "/clip.bag --reference " + colours + " --output " + colours, colours,
                {"--output", "--reference"});
  expectRefused("init_layout",
                dir + "/clip.bag --rig " + kSource + "/config/rig.yaml --colours " + colours + " --out " + dir + "/clip.bag",
                dir + "/clip.bag", {"--out", "the clip"});
  // evaluate: the JSON and the plots may not be the bags it reads.
  ASSERT_EQ(runTool("process", dir + "/clip.bag --out " + dir + "/result.bag --no-progress").status, 0);
  expectRefused("evaluate", "--truth " + dir + "/clip.bag --result " + dir + "/result.bag --json " + dir + "/clip.bag",
                dir + "/clip.bag", {"--json", "--truth"});
}

TEST(OutputSafety, WriteErrorsAreStatusOneWithThePathAndTheReason) {
  const std::string dir = clipDir();
  const std::string clip = dir + "/clip.bag";
  const std::string out = freshDir("write_errors");
  for (const std::string option : {"--out", "--csv", "--trc", "--c3d", "--timings", "--blendshapes"}) {
    const std::string args =
        clip + " --no-progress " + (option == "--out" ? "" : "--out " + out + "/r.bag ") + option + " /dev/full";
    const Outcome o = runTool("process", args);
    EXPECT_EQ(o.status, 1) << "process " << args << " (signal " << o.signal << ")\n" << o.err;
    EXPECT_TRUE(has(o.err, "/dev/full")) << o.err;
    EXPECT_TRUE(has(o.err, "No space left on device")) << o.err;
    // The run failed: its other outputs are not left behind, neither in place nor half written.
    EXPECT_FALSE(fs::exists(out + "/r.bag")) << args;
    EXPECT_TRUE(leftovers(out).empty()) << args;
  }
  const Outcome missing = runTool("process", clip + " --no-progress --out " + out + "/no/such/folder/r.bag");
  EXPECT_EQ(missing.status, 1) << missing.err;
  EXPECT_TRUE(has(missing.err, out + "/no/such/folder/r.bag")) << missing.err;
  EXPECT_TRUE(has(missing.err, "No such file or directory")) << missing.err;
  // A file where a folder should be.
  std::ofstream(out + "/plain") << "x";
  const Outcome not_folder = runTool("process", clip + " --no-progress --out " + out + "/plain/r.bag");
  EXPECT_EQ(not_folder.status, 1) << not_folder.err;
  EXPECT_TRUE(has(not_folder.err, "not a folder")) << not_folder.err;

  // The other tools that write files.
  const Outcome sim = runTool("simulate", "--out /dev/full --frames 2 --layout-out " + out + "/l.yaml --quiet");
  EXPECT_EQ(sim.status, 1) << sim.err;
  EXPECT_TRUE(has(sim.err, "/dev/full")) << sim.err;
  EXPECT_FALSE(fs::exists(out + "/l.yaml"));
  const Outcome conv = runTool("convert_config", kSource + "/config/rig.yaml /dev/full");
  EXPECT_EQ(conv.status, 1) << conv.err;
  EXPECT_TRUE(has(conv.err, "/dev/full") && has(conv.err, "No space left on device")) << conv.err;
  ASSERT_EQ(runTool("process", clip + " --out " + out + "/result.bag --no-progress").status, 0);
  const Outcome json = runTool("evaluate", "--truth " + clip + " --result " + out + "/result.bag --json /dev/full");
  EXPECT_EQ(json.status, 1) << json.err;
  EXPECT_TRUE(has(json.err, "/dev/full") && has(json.err, "No space left on device")) << json.err;
  EXPECT_TRUE(leftovers(out).empty());
}

TEST(OutputSafety, ASuccessfulRunReplacesTheOutputsOnlyWhenDone) {
  const std::string dir = clipDir();
  const std::string out = freshDir("replace");
  std::ofstream(out + "/m.csv") << "an older export\n";
  // A run that fails late (its timings cannot be written) keeps the older file.
  const Outcome failed =
      runTool("process", dir + "/clip.bag --no-progress --out " + out + "/r.bag --csv " + out + "/m.csv --timings /dev/full");
  EXPECT_EQ(failed.status, 1) << failed.err;
  EXPECT_EQ(slurp(out + "/m.csv"), "an older export\n");
  const Outcome ok = runTool("process", dir + "/clip.bag --no-progress --out " + out + "/r.bag --csv " + out + "/m.csv");
  EXPECT_EQ(ok.status, 0) << ok.err;
  EXPECT_TRUE(has(slurp(out + "/m.csv"), "frame,time_s"));
  EXPECT_TRUE(leftovers(out).empty());
}

TEST(OutputSafety, NoUsableResultIsStatusThreeWithTheCounts) {
  const std::string dir = freshDir("no_result");
  // Every frame skipped: mono8 images.
  writeImageBag(dir + "/mono.bag", 3, [](int f) { return image("mono8", CV_8UC1, 10.0 + f); });
  const Outcome mono = runTool("process", dir + "/mono.bag --no-progress --out " + dir + "/r1.bag");
  EXPECT_EQ(mono.status, 3) << mono.err;
  EXPECT_TRUE(has(mono.err, "0 frames processed, 3 skipped")) << mono.err;
  // Black images: processed, but no marker and so no head in any frame.
  writeImageBag(dir + "/black.bag", 3, [](int f) { return image("bgr8", CV_8UC3, 10.0 + f); });
  const Outcome black = runTool("process", dir + "/black.bag --no-progress --out " + dir + "/r2.bag");
  EXPECT_EQ(black.status, 3) << black.err;
  EXPECT_TRUE(has(black.err, "3 frames processed, 0 skipped, head lost in 3")) << black.err;
  // The clip itself: done.
  EXPECT_EQ(runTool("process", clipDir() + "/clip.bag --no-progress --out " + dir + "/r3.bag").status, 0);
}

TEST(OutputSafety, ZeroStampsNameTheFrameAndTheTopic) {
  const std::string dir = freshDir("zero_stamps");
  writeImageBag(dir + "/zero.bag", 3, [](int f) { return image("bgr8", CV_8UC3, f == 1 ? 0.0 : 10.0 + f); });
  const Outcome o = runTool("process", dir + "/zero.bag --no-progress --out " + dir + "/r.bag");
  EXPECT_EQ(o.status, 3) << o.err;  // black frames: the head is lost in the others
  EXPECT_TRUE(has(o.err, "frame 1")) << o.err;
  EXPECT_TRUE(has(o.err, "/camera/image_raw")) << o.err;
  EXPECT_TRUE(has(o.err, "stamp 0")) << o.err;
  EXPECT_TRUE(has(o.out, "2 frames")) << o.out;
}

TEST(OutputSafety, ACutOffBagIsNamedWithTheHintToReindexIt) {
  const std::string dir = freshDir("cut_off");
  const std::string bytes = slurp(clipDir() + "/clip.bag");
  for (const double keep : {0.5, 0.99}) {
    std::ofstream(dir + "/cut.bag", std::ios::binary) << bytes.substr(0, static_cast<std::size_t>(keep * bytes.size()));
    const Outcome o = runTool("process", dir + "/cut.bag --no-progress --out " + dir + "/r.bag");
    EXPECT_EQ(o.status, 1) << o.err;
    EXPECT_TRUE(has(o.err, dir + "/cut.bag")) << o.err;
    EXPECT_TRUE(has(o.err, "rosbag reindex")) << o.err;
    EXPECT_FALSE(fs::exists(dir + "/r.bag"));
  }
}
