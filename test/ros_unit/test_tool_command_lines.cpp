// The tools' command lines (src/tools/command_line.h over Boost.Program_options), run as the built
// programs: --help exits 0 and lists every option; an unknown option, a value that is not a number
// or out of range, and a missing value exit with the usage status 2 and a message naming the option.
#include <gtest/gtest.h>

#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

namespace {

struct Outcome {
  int status = -1;
  std::string out, err;
};

std::string slurp(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// The tools are built beside this test binary (devel/lib/mirror_mocap).
std::string toolPath(const std::string& tool) {
  char buffer[4096];
  const ssize_t n = readlink("/proc/self/exe", buffer, sizeof(buffer) - 1);
  const std::string self(buffer, n > 0 ? static_cast<std::size_t>(n) : 0);
  return self.substr(0, self.rfind('/') + 1) + tool;
}

Outcome run(const std::string& tool, const std::string& args) {
  const std::string base = ::testing::TempDir() + "/mirror_mocap_cli_" + std::to_string(getpid());
  const int status =
      std::system((toolPath(tool) + " " + args + " > " + base + ".out 2> " + base + ".err < /dev/null").c_str());
  Outcome o;
  o.status = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  o.out = slurp(base + ".out");
  o.err = slurp(base + ".err");
  std::remove((base + ".out").c_str());
  std::remove((base + ".err").c_str());
  return o;
}

bool has(const std::string& text, const std::string& part) { return text.find(part) != std::string::npos; }

// --help and -h: status 0, every option on stdout, nothing on stderr.
void expectHelpLists(const std::string& tool, const std::string& mode, const std::vector<std::string>& options) {
  for (const std::string flag : {"--help", "-h"}) {
    const Outcome o = run(tool, mode + flag);
    EXPECT_EQ(o.status, 0) << tool << " " << mode << flag << ": " << o.err;
    EXPECT_TRUE(o.err.empty()) << o.err;
    for (const std::string& option : options) EXPECT_TRUE(has(o.out, option)) << tool << " " << mode << flag << " lacks " << option << ":\n" << o.out;
  }
}

// Status 2 and one error line naming `option` (or the given words), then a hint to --help.
void expectUsageError(const std::string& tool, const std::string& args, const std::string& named) {
  const Outcome o = run(tool, args);
  EXPECT_EQ(o.status, 2) << tool << " " << args << ": " << o.err;
  EXPECT_TRUE(has(o.err, named)) << tool << " " << args << ": the message names " << named << ": " << o.err;
  EXPECT_TRUE(has(o.err, "--help")) << o.err;
  EXPECT_TRUE(o.out.empty()) << o.out;
}

}  // namespace

TEST(ToolCommandLines, Simulate) {
  expectHelpLists("simulate", "",
                  {"--out FILE", "--frames N", "--markers N (=300)", "--colour-classes N (=4)", "--marker-diameter M (=0.0035)",
                   "--head-markers N (=7)", "--motion FILE", "--motion-start S (=0)", "--expression NAME (=talking)",
                   "--rig FILE", "--seed S (=1)", "--noise SIGMA (=2)", "--head-rotation DEG (=25)",
                   "--head-translation M (=0.03)", "--neutral-seconds S (=0)", "--interlaced", "--start-stamp S (=1)",
                   "--layout-out FILE", "--colours-out FILE", "--png-frame K FILE", "--quiet", "metres", "exit codes"});
  const std::string out = " --out " + ::testing::TempDir() + "/mirror_mocap_cli_never_written.bag";
  expectUsageError("simulate", "", "--out");
  expectUsageError("simulate", out + " --bogus", "--bogus");
  expectUsageError("simulate", out + " --frames 12abc", "--frames");
  expectUsageError("simulate", out + " --frames 0", "--frames");
  expectUsageError("simulate", out + " --markers 20", "--markers");
  expectUsageError("simulate", out + " --marker-diameter nan", "--marker-diameter");
  expectUsageError("simulate", out + " --seed -1", "--seed");
  expectUsageError("simulate", out + " --expression frown", "--expression");
  expectUsageError("simulate", out + " --png-frame 3", "--png-frame");
  expectUsageError("simulate", out + " --png-frame x f.png", "--png-frame");
  expectUsageError("simulate", out + " --noise", "--noise");
  expectUsageError("simulate", out + " --quiet=1", "--quiet");
  expectUsageError("simulate", out + " stray", "stray");
  // A hidden head marker: its specification, and an id that is no head marker.
  expectHelpLists("simulate", "", {"--hide-head-marker ID:FROM:TO:VIEWS"});
  expectUsageError("simulate", out + " --hide-head-marker 303:5:2:frontal", "--hide-head-marker");
  expectUsageError("simulate", out + " --hide-head-marker 303:1:2:top", "top");
  expectUsageError("simulate", out + " --hide-head-marker 5:1:2:frontal", "not a head marker");
}

TEST(ToolCommandLines, Process) {
  expectHelpLists("process", "",
                  {"--out FILE", "--csv FILE", "--trc FILE", "--c3d FILE", "--export-frame F (=head)", "--timings FILE",
                   "--rig FILE", "--colours FILE", "--layout FILE", "--image-topic T (=/camera/image_raw)",
                   "--info-topic T (=/camera/camera_info)", "--head-frame F (=head)", "--fps F", "--start-stamp S (=1)",
                   "--max-frames N", "--no-progress", "CLIP"});
  expectUsageError("process", "clip.bag", "--out");
  expectUsageError("process", "--out r.bag", "no input clip");
  expectUsageError("process", "clip.bag --out r.bag --bogus", "--bogus");
  expectUsageError("process", "frames/ --out r.bag --fps 30fps", "--fps");
  expectUsageError("process", "frames/ --out r.bag --fps -30", "fps");
  expectUsageError("process", "clip.bag --out r.bag --max-frames 0", "--max-frames");
  expectUsageError("process", "clip.bag --out r.bag --export-frame world", "--export-frame");
  expectUsageError("process", "a.bag b.png --out r.bag", "a bag must be the only input");
}

TEST(ToolCommandLines, Evaluate) {
  expectHelpLists("evaluate", "",
                  {"--truth FILE", "--result FILE", "--json FILE", "--plots DIR", "--timings FILE",
                   "--truth-topic T (=/ground_truth/markers)", "--truth-head-frame F (=head_truth)",
                   "--markers-topic T (=/markers)", "--pose-topic T (=/head_pose)", "--head-frame F (=head)",
                   "--camera-frame F (=camera_optical_frame)", "--swap-frames N (=4)", "--stamp-tolerance S"});
  expectUsageError("evaluate", "--truth t.bag", "--result");
  expectUsageError("evaluate", "--truth t.bag --result r.bag --bogus", "--bogus");
  expectUsageError("evaluate", "--truth t.bag --result r.bag --swap-frames 2.5", "--swap-frames");
  expectUsageError("evaluate", "--truth t.bag --result r.bag --swap-frames 0", "--swap-frames");
  expectUsageError("evaluate", "--truth t.bag --result r.bag --stamp-tolerance -0.1", "--stamp-tolerance");
  expectUsageError("evaluate", "--truth t.bag --result r.bag --stamp-tolerance inf", "--stamp-tolerance");
}

TEST(ToolCommandLines, TrainColours) {
  expectHelpLists("train_colours", "",
                  {"--bag FILE", "--topic NAME (=/camera/image_raw)", "--max-frames N (=100)", "--classes K",
                   "--reference FILE", "--names a,b,...", "--output FILE", "--brightness T (=0.3)", "--samples S (=6)",
                   "--max-pixels N (=200000)", "--seed N (=1)"});
  expectUsageError("train_colours", "img.png", "--output");
  expectUsageError("train_colours", "--output x.yaml", "either --bag or image files");
  expectUsageError("train_colours", "--output x.yaml img.png --bogus 1", "--bogus");
  expectUsageError("train_colours", "--output x.yaml img.png --samples 6x", "--samples");
  expectUsageError("train_colours", "--output x.yaml img.png --max-pixels 99", "--max-pixels");
  expectUsageError("train_colours", "--output x.yaml img.png --brightness 0", "--brightness");
  expectUsageError("train_colours", "--output x.yaml img.png --names a,b --reference c.yaml", "--names");
}

TEST(ToolCommandLines, Soak) {
  expectHelpLists("soak", "",
                  {"--frames N (=3000)", "--rate HZ (=30)", "--unpaced", "--in-flight K (=2)", "--cpu C", "--workers W (=4)",
                   "--markers N (=300)", "--clip-frames F (=120)", "--rig FILE", "--colours FILE", "--progress SECONDS"});
  expectUsageError("soak", "--bogus", "--bogus");
  expectUsageError("soak", "--frames 12abc", "--frames");
  expectUsageError("soak", "--frames -1", "--frames");
  expectUsageError("soak", "--rate fast", "--rate");
  expectUsageError("soak", "--workers 0", "--workers");
}

TEST(ToolCommandLines, CalibrateMirrors) {
  expectHelpLists("calibrate_mirrors", "", {"board", "pairs", "virtual-pose", "--pattern COLSxROWS", "--known I J METRES",
                                            "--model-scale S (=1)"});
  expectHelpLists("calibrate_mirrors", "board ",
                  {"--rig RIG.yaml", "--mirror left|right", "--pattern COLSxROWS", "--square METRES", "--out OUT.yaml",
                   "IMAGE..."});
  expectHelpLists("calibrate_mirrors", "pairs ",
                  {"--rig RIG.yaml", "--mirror left|right", "--pairs FILE", "--known I J METRES", "--out OUT.yaml"});
  expectHelpLists("calibrate_mirrors", "virtual-pose ",
                  {"--camera K.txt", "--model MODEL.txt", "--model-scale S (=1)", "CORNERS.txt..."});
  const std::string board = "board --rig rig.yaml --mirror left --pattern 7x5 --out o.yaml";
  const std::string pairs = "pairs --rig rig.yaml --mirror right --pairs p.txt --out o.yaml";
  expectUsageError("calibrate_mirrors", "", "no mode");
  expectUsageError("calibrate_mirrors", "tripod", "tripod");
  expectUsageError("calibrate_mirrors", board + " --square 0.03 --bogus a.png", "--bogus");
  expectUsageError("calibrate_mirrors", board + " --square 3cm a.png", "--square");
  expectUsageError("calibrate_mirrors", board + " --square -0.03 a.png", "--square");
  expectUsageError("calibrate_mirrors", board + " --square 0.03", "no images");
  expectUsageError("calibrate_mirrors", "board --rig rig.yaml --mirror up --pattern 7x5 --square 0.03 --out o.yaml a.png",
                   "--mirror");
  expectUsageError("calibrate_mirrors", "board --rig rig.yaml --mirror left --pattern 5x5 --square 0.03 --out o.yaml a.png",
                   "--pattern");
  expectUsageError("calibrate_mirrors", "board --rig rig.yaml --mirror left --pattern 7x5a --square 0.03 --out o.yaml a.png",
                   "--pattern");
  expectUsageError("calibrate_mirrors", pairs, "--known");
  expectUsageError("calibrate_mirrors", pairs + " --known 0 1", "--known");
  expectUsageError("calibrate_mirrors", pairs + " --known 0 x 0.1", "--known");
  expectUsageError("calibrate_mirrors", pairs + " --known 0 1 0.1m", "--known");
  expectUsageError("calibrate_mirrors", pairs + " --known 0 1 0.1 stray", "stray");
  expectUsageError("calibrate_mirrors", "virtual-pose --camera K.txt --model m.txt --model-scale 1e-3x c.txt",
                   "--model-scale");
  expectUsageError("calibrate_mirrors", "virtual-pose --camera K.txt --model m.txt", "no corner files");
}

// --known takes its three values, and the tool goes on to read the files (missing: status 1).
TEST(ToolCommandLines, CalibrateMirrorsKnownTakesThreeValues) {
  const Outcome o = run("calibrate_mirrors",
                        "pairs --rig /nonexistent/rig.yaml --mirror right --pairs p.txt --known 0 1 0.1 --out o.yaml");
  EXPECT_EQ(o.status, 1) << o.err;
  EXPECT_TRUE(has(o.err, "/nonexistent/rig.yaml")) << o.err;
}
