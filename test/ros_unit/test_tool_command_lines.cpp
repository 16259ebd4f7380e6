// The tools' command lines (src/tools/command_line.h over Boost.Program_options), run as the built
// programs: --help exits 0 and lists every option; an unknown option, a value that is not a number
// or out of range, and a missing value exit with the usage status 2 and a message naming the option.
#include <gtest/gtest.h>

#include "tool_runner.h"

#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

namespace {

using tool_test::Outcome;
using tool_test::slurp;

Outcome run(const std::string& tool, const std::string& args) { return tool_test::runTool(tool, args); }

bool has(const std::string& text, const std::string& part) { return text.find(part) != std::string::npos; }

// --help and -h: status 0, every option on stdout, nothing on stderr.
void expectHelpLists(const std::string& tool, const std::string& mode, const std::vector<std::string>& options) {
  for (const std::string flag : {"--help", "-h"}) {
    const Outcome o = run(tool, mode + flag);
    EXPECT_EQ(o.status, 0) << tool << " " << mode << flag << ": " << o.err;
    EXPECT_TRUE(o.err.empty()) << o.err;
    for (const std::string& option : options)
      EXPECT_TRUE(has(o.out, option)) << tool << " " << mode << flag << " lacks " << option << ":\n" << o.out;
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
                  {"--out FILE",
                   "--frames N",
                   "--markers N (=300)",
                   "--colour-classes N (=4)",
                   "--marker-diameter M (=0.0035)",
                   "--head-markers N (=7)",
                   "--motion FILE",
                   "--motion-start S (=0)",
                   "--expression NAME (=talking)",
                   "--rig FILE",
                   "--seed S (=1)",
                   "--noise SIGMA (=2)",
                   "--head-rotation DEG (=25)",
                   "--head-translation M (=0.03)",
                   "--neutral-seconds S (=0)",
                   "--interlaced",
                   "--start-stamp S (=1)",
                   "--layout-out FILE",
                   "--colours-out FILE",
                   "--png-frame K FILE",
                   "--quiet",
                   "metres",
                   "exit codes"});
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
  expectHelpLists(
      "process", "",
      {"--out FILE", "--csv FILE", "--trc FILE", "--c3d FILE", "--export-frame F (=head)", "--timings FILE", "--rig FILE",
       "--colours FILE", "--layout FILE", "--image-topic T (=/camera/image_raw)", "--info-topic T (=/camera/camera_info)",
       "--head-frame F (=head)", "--fps F", "--start-stamp S (=1)", "--max-frames N", "--no-progress", "CLIP"});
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
                  {"--bag FILE", "--topic NAME (=/camera/image_raw)", "--max-frames N (=100)", "--classes K", "--reference FILE",
                   "--names a,b,...", "--output FILE", "--brightness T (=0.3)", "--samples S (=6)", "--max-pixels N (=200000)",
                   "--seed N (=1)"});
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
  expectHelpLists("calibrate_mirrors", "",
                  {"board", "pairs", "virtual-pose", "--pattern COLSxROWS", "--known I J METRES", "--model-scale S (=1)"});
  expectHelpLists(
      "calibrate_mirrors", "board ",
      {"--rig RIG.yaml", "--mirror left|right", "--pattern COLSxROWS", "--square METRES", "--out OUT.yaml", "IMAGE..."});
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
  expectUsageError("calibrate_mirrors", "virtual-pose --camera K.txt --model m.txt --model-scale 1e-3x c.txt", "--model-scale");
  expectUsageError("calibrate_mirrors", "virtual-pose --camera K.txt --model m.txt", "no corner files");
}

// --known takes its three values, and the tool goes on to read the files (missing: status 1).
TEST(ToolCommandLines, CalibrateMirrorsKnownTakesThreeValues) {
  const Outcome o =
      run("calibrate_mirrors", "pairs --rig /nonexistent/rig.yaml --mirror right --pairs p.txt --known 0 1 0.1 --out o.yaml");
  EXPECT_EQ(o.status, 1) << o.err;
  EXPECT_TRUE(has(o.err, "/nonexistent/rig.yaml")) << o.err;
}

TEST(ToolCommandLines, InitLayout) {
  expectHelpLists("init_layout", "",
                  {"--out FILE", "--rig FILE", "--colours FILE", "--head-colour K", "--head-pixels x,y ...", "--pick",
                   "--scan FILE", "--pairs FILE", "--image FILE", "--neutral-frames N (=60)", "--watch-frames N (=90)",
                   "--rigidity M (=0.0005)", "--accept-motion", "exit codes"});
  expectUsageError("init_layout", "clip.bag", "--out");
  expectUsageError("init_layout", "--out l.yaml", "no input clip");
  expectUsageError("init_layout", "clip.bag --out l.yaml --head-colour 1 --pick", "give one of");
  expectUsageError("init_layout", "clip.bag --out l.yaml --head-pixels 12", "x,y");
  expectUsageError("init_layout", "clip.bag --out l.yaml --scan face.obj", "--scan and --pairs go together");
  expectUsageError("init_layout", "clip.bag --out l.yaml --neutral-frames 3", "--neutral-frames");
}

// init_layout on a simulated clip with a neutral start: a layout with the head markers by colour,
// the first frame drawn; bad input (too few designated head markers, a scan in centimetres, --pick
// without a display) exits 1 with a message that says what to do and writes no layout.
TEST(ToolCommandLines, InitLayoutOnASimulatedClip) {
  const std::string dir = ::testing::TempDir() + "/mirror_mocap_init_" + std::to_string(getpid());
  ASSERT_EQ(std::system(("mkdir -p " + dir).c_str()), 0);
  const std::string rig = " --rig " MIRROR_MOCAP_SOURCE_DIR "/config/rig.yaml";
  const Outcome sim = run("simulate", "--out " + dir +
                                          "/clip.bag --frames 75 --markers 100 --seed 3 --neutral-start 2.5 "
                                          "--head-colour 3 --scan-out " +
                                          dir + "/face.obj --layout-out " + dir + "/truth.layout.yaml --quiet" + rig);
  ASSERT_EQ(sim.status, 0) << sim.err;
  const std::string clip = dir + "/clip.bag" + rig + " --neutral-frames 70";
  const Outcome ok = run("init_layout", clip + " --head-colour 3 --out " + dir + "/l.yaml --image " + dir + "/first.png");
  ASSERT_EQ(ok.status, 0) << ok.out << ok.err;
  EXPECT_TRUE(has(ok.out, "suspected ghosts")) << ok.out;
  const std::string layout = slurp(dir + "/l.yaml");
  std::size_t head_markers = 0;
  for (std::size_t at = layout.find("head: 1"); at != std::string::npos; at = layout.find("head: 1", at + 1)) ++head_markers;
  EXPECT_GE(head_markers, 5u) << "of the 7 head markers, in the layout";
  EXPECT_LE(head_markers, 7u) << "only the head colour's markers";
  EXPECT_TRUE(has(ok.out, "head markers: " + std::to_string(head_markers) + " ")) << ok.out;
  EXPECT_FALSE(slurp(dir + "/first.png").empty());
  // From the scan and its true pairs.
  const Outcome scan = run("init_layout", dir + "/clip.bag" + rig + " --head-colour 3 --scan " + dir + "/face.obj --pairs " +
                                              dir + "/face.pairs.yaml --out " + dir + "/scan.yaml");
  EXPECT_EQ(scan.status, 0) << scan.out << scan.err;
  EXPECT_TRUE(has(scan.out, "scan registered by 6 pairs")) << scan.out;

  // process without a layout on a rig of its own (and a colours file naming the head colour)
  // initialises one and writes it beside its result.
  {
    std::ofstream colours(dir + "/colours.yaml");
    colours << slurp(MIRROR_MOCAP_SOURCE_DIR "/config/colours.yaml") << "head_colour: 3\n";
  }
  const Outcome processed =
      run("process", dir + "/clip.bag" + rig + " --colours " + dir + "/colours.yaml --out " + dir + "/result.bag --no-progress");
  EXPECT_EQ(processed.status, 0) << processed.out << processed.err;
  EXPECT_TRUE(has(processed.out, "layout initialised from the clip written to " + dir + "/result.layout.yaml")) << processed.out;
  EXPECT_TRUE(has(slurp(dir + "/result.layout.yaml"), "head: 1"));

  const auto refused = [&](const std::string& args, const std::string& says) {
    const std::string out = dir + "/never.yaml";
    const Outcome o = run("init_layout", args + " --out " + out);
    EXPECT_EQ(o.status, 1) << args << ": " << o.out << o.err;
    EXPECT_TRUE(has(o.err, says)) << args << ": " << o.err;
    EXPECT_FALSE(std::ifstream(out).good()) << args << ": a layout was written";
  };
  refused(clip + " --head-pixels 10,10", "no marker found in the first frame");
  {
    std::ifstream in(dir + "/face.obj");
    std::ofstream out(dir + "/face_cm.obj");
    std::string line;
    while (std::getline(in, line)) {
      if (line.rfind("v ", 0) == 0) {
        double x, y, z;
        std::sscanf(line.c_str(), "v %lf %lf %lf", &x, &y, &z);
        out << "v " << 100 * x << ' ' << 100 * y << ' ' << 100 * z << '\n';
      } else {
        out << line << '\n';
      }
    }
  }
  refused(clip + " --head-colour 3 --scan " + dir + "/face_cm.obj --pairs " + dir + "/face.pairs.yaml", "centimetres");
  const char* display = std::getenv("DISPLAY");
  const std::string saved = display ? display : "";
  unsetenv("DISPLAY");
  refused(clip + " --pick", "--pick needs a display");
  if (display) setenv("DISPLAY", saved.c_str(), 1);
  std::system(("rm -rf " + dir).c_str());
}
