// core::OutputFiles: an output that is an input or another output is refused, compared as files
// (also under another name, through a symbolic link or a hard link); outputs are written under a
// temporary name and appear only on commit (a run that fails keeps the file the name held);
// write errors name the file and the system's reason; an output folder is made under a temporary
// name too, and never merged into one that exists.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "mirror_mocap/core/output_files.h"

using namespace mirror_mocap::core;
namespace fs = std::filesystem;

namespace {

std::string freshDir(const std::string& name) {
  const std::string dir = ::testing::TempDir() + "/mirror_mocap_output_files_" + name;
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

std::string readFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

void writeText(const std::string& path, const std::string& text) { std::ofstream(path, std::ios::binary) << text; }

// The message of the OutputClash that adding `output` throws ("" and a failure when none).
std::string clashOf(OutputFiles& files, const std::string& output, const std::string& what) {
  try {
    files.addOutput(output, what);
  } catch (const OutputClash& e) {
    return e.what();
  }
  ADD_FAILURE() << output << " was accepted";
  return "";
}

bool has(const std::string& text, const std::string& part) { return text.find(part) != std::string::npos; }

}  // namespace

TEST(OutputFiles, AnOutputThatIsAnInputIsRefusedByFileNotByName) {
  const std::string dir = freshDir("inputs");
  const std::string input = dir + "/clip.bag";
  writeText(input, "recorded data");
  fs::create_symlink(input, dir + "/link.bag");
  fs::create_hard_link(input, dir + "/hard.bag");
  fs::create_directories(dir + "/sub");
  for (const std::string& name : {input, dir + "/./clip.bag", dir + "/sub/../clip.bag", dir + "/link.bag", dir + "/hard.bag"}) {
    OutputFiles files;
    files.addInput(input, "the clip");
    const std::string message = clashOf(files, name, "--out");
    EXPECT_TRUE(has(message, "--out '" + name + "' is the same file as the clip '" + input + "'")) << message;
  }
  EXPECT_EQ(readFile(input), "recorded data");
  // An input added after the output is checked as well.
  OutputFiles files;
  files.addOutput(dir + "/hard.bag", "--csv");
  EXPECT_THROW(files.addInput(input, "the clip"), OutputClash);
}

TEST(OutputFiles, TwoOutputsThatAreOneFileAreRefused) {
  const std::string dir = freshDir("outputs");
  {
    OutputFiles files;  // a new file under two spellings
    files.addOutput(dir + "/m.csv", "--csv");
    EXPECT_TRUE(has(clashOf(files, dir + "/./m.csv", "--trc"), "--trc '" + dir + "/./m.csv' is the same file as --csv"));
  }
  writeText(dir + "/old.csv", "old");
  fs::create_hard_link(dir + "/old.csv", dir + "/old_hard.csv");
  {
    OutputFiles files;  // an existing file and a hard link to it
    files.addOutput(dir + "/old.csv", "--csv");
    EXPECT_FALSE(clashOf(files, dir + "/old_hard.csv", "--trc").empty());
  }
  // Devices are written in place and may be named twice.
  OutputFiles files;
  EXPECT_EQ(files.addOutput("/dev/null", "--csv"), "/dev/null");
  EXPECT_EQ(files.addOutput("/dev/null", "--trc"), "/dev/null");
  // A folder is no output file.
  EXPECT_TRUE(has(clashOf(files, dir, "--out"), "is a folder"));
}

TEST(OutputFiles, OutputsAppearOnlyOnCommit) {
  const std::string dir = freshDir("commit");
  const std::string target = dir + "/result.csv";
  writeText(target, "the previous result");
  {
    OutputFiles files;
    const std::string temp = files.addOutput(target, "--csv");
    EXPECT_NE(temp, target);
    EXPECT_EQ(fs::path(temp).parent_path(), fs::path(target).parent_path());  // same folder: rename stays atomic
    files.write(target, [](const std::string& path) { writeText(path, "half a res"); });
    EXPECT_EQ(readFile(target), "the previous result");
    // No commit: the run failed.
  }
  EXPECT_EQ(readFile(target), "the previous result");
  EXPECT_EQ(std::distance(fs::directory_iterator(dir), fs::directory_iterator()), 1) << "a temporary file was left";
  {
    OutputFiles files;
    files.addOutput(target, "--csv");
    files.addOutput(dir + "/new.trc", "--trc");
    files.write(target, [](const std::string& path) { writeText(path, "the new result"); });
    files.write(dir + "/new.trc", [](const std::string& path) { writeText(path, "trc"); });
    files.commit();
  }
  EXPECT_EQ(readFile(target), "the new result");
  EXPECT_EQ(readFile(dir + "/new.trc"), "trc");
  EXPECT_EQ(std::distance(fs::directory_iterator(dir), fs::directory_iterator()), 2);
  // Through a symbolic link, the file it points to is replaced (the link stays).
  fs::create_symlink(target, dir + "/link.csv");
  {
    OutputFiles files;
    files.addOutput(dir + "/link.csv", "--csv");
    files.write(dir + "/link.csv", [](const std::string& path) { writeText(path, "through the link"); });
    files.commit();
  }
  EXPECT_TRUE(fs::is_symlink(dir + "/link.csv"));
  EXPECT_EQ(readFile(target), "through the link");
}

TEST(OutputFiles, AnOutputFolderAppearsWholeOnCommitAndIsNeverMergedInto) {
  const std::string dir = freshDir("folder");
  const std::string target = dir + "/frames";
  {
    OutputFiles files;
    const std::string temp = files.addOutputFolder(target, "--obj-sequence");
    EXPECT_NE(temp, target);
    EXPECT_EQ(fs::path(temp).parent_path(), fs::path(target).parent_path());
    EXPECT_TRUE(fs::is_directory(temp));
    writeText(temp + "/frame_0.obj", "v 0 0 0\n");
    EXPECT_FALSE(fs::exists(target));
    // No commit: the run failed, the folder goes with what was written into it.
  }
  EXPECT_EQ(std::distance(fs::directory_iterator(dir), fs::directory_iterator()), 0) << "a temporary folder was left";
  {
    OutputFiles files;
    const std::string temp = files.addOutputFolder(target, "--obj-sequence");
    writeText(temp + "/frame_0.obj", "v 0 0 0\n");
    EXPECT_EQ(files.writePath(target), temp);
    files.commit();
  }
  EXPECT_EQ(readFile(target + "/frame_0.obj"), "v 0 0 0\n");
  EXPECT_EQ(std::distance(fs::directory_iterator(dir), fs::directory_iterator()), 1);
  // A folder that exists (the last run's) is refused, and so is one that another output names.
  OutputFiles files;
  try {
    files.addOutputFolder(target, "--obj-sequence");
    ADD_FAILURE() << "an existing folder was accepted";
  } catch (const OutputClash& e) {
    EXPECT_NE(std::string(e.what()).find("exists already"), std::string::npos) << e.what();
  }
  EXPECT_EQ(readFile(target + "/frame_0.obj"), "v 0 0 0\n");
  files.addOutput(dir + "/new", "--csv");
  EXPECT_THROW(files.addOutputFolder(dir + "/new", "--obj-sequence"), OutputClash);
  EXPECT_THROW(files.addOutputFolder(dir + "/missing/frames", "--obj-sequence"), WriteError);
}

TEST(OutputFiles, WriteErrorsNameTheFileAndTheReason) {
  const std::string dir = freshDir("errors");
  OutputFiles files;
  try {
    files.addOutput(dir + "/missing/x.csv", "--csv");
    ADD_FAILURE() << "a missing folder was accepted";
  } catch (const WriteError& e) {
    EXPECT_TRUE(has(e.what(), dir + "/missing/x.csv")) << e.what();
    EXPECT_TRUE(has(e.what(), "No such file or directory")) << e.what();
  }
  // A full disk shows when the last buffer is written: closeWritten reports it.
  files.addOutput("/dev/full", "--timings");
  try {
    files.write("/dev/full", [](const std::string& path) {
      std::ofstream out = openForWriting(path, "timings file");
      out << "stage,seconds\n";
      closeWritten(out, path, "timings file");
    });
    ADD_FAILURE() << "writing /dev/full succeeded";
  } catch (const WriteError& e) {
    EXPECT_TRUE(has(e.what(), "cannot write timings file '/dev/full': No space left on device")) << e.what();
  }
  // The errors of a writer name the file asked for, not its temporary name.
  files.addOutput(dir + "/x.csv", "--csv");
  try {
    files.write(dir + "/x.csv", [](const std::string& path) { throw std::runtime_error("CSV '" + path + "': bad"); });
    ADD_FAILURE();
  } catch (const WriteError& e) {
    EXPECT_EQ(std::string(e.what()), "CSV '" + dir + "/x.csv': bad");
  }
  EXPECT_THROW(writeFileBytes("/dev/full", "C3D file", std::string(100000, 'x')), WriteError);
}
