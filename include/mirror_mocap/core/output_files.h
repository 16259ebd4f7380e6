// The files a program writes, kept from harming what it reads and from being left half written:
//   - an output may be neither one of the run's inputs nor another of its outputs, compared as
//     files (device and inode), so also under another name, through a symbolic link or a hard link;
//   - each output (a file, or a folder of files) is written under a temporary name in its own
//     folder and renamed into place only
//     when the whole run has succeeded (commit), so that a failed run leaves no half-written file
//     and keeps the file the name held before;
//   - every write error is a WriteError naming the file and the system's reason.
// An output that exists and is not a regular file (a device such as /dev/null or /dev/full, a
// pipe) is written in place: it cannot be renamed over, and it holds no data to lose.
#pragma once

#include <sys/stat.h>
#include <sys/types.h>

#include <opencv2/core.hpp>

#include <fstream>
#include <functional>
#include <stdexcept>
#include <string>
#include <vector>

namespace mirror_mocap {
namespace core {

// An output that is also an input or another output: a command line the program cannot run
// with, found before anything is written.
class OutputClash : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

// Writing an output failed; the message names the file and the reason.
class WriteError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// The reason of the last failed system call (strerror(errno)), "" when errno is 0.
std::string systemReason();

// Opens `path` for writing (truncating it); WriteError "cannot write WHAT 'PATH': REASON".
std::ofstream openForWriting(const std::string& path, const std::string& what, bool binary = false);
// Closes a stream opened for writing and checks that everything reached the file (a full disk
// shows only here, when the last buffer is flushed); WriteError naming the file otherwise.
void closeWritten(std::ofstream& out, const std::string& path, const std::string& what);
// Writes `bytes` to `path` (open, write, close, each checked).
void writeFileBytes(const std::string& path, const std::string& what, const std::string& bytes);
// Encodes `image` in the format of the file extension `format` (".png", ".jpg", as cv::imencode
// takes it) and writes it to `path` like writeFileBytes; std::runtime_error naming WHAT and PATH
// when the image cannot be encoded so.
void writeImageFile(const std::string& path, const std::string& what, const cv::Mat& image, const std::string& format);

class OutputFiles {
 public:
  OutputFiles() = default;
  OutputFiles(const OutputFiles&) = delete;
  OutputFiles& operator=(const OutputFiles&) = delete;
  // Removes the temporary files of outputs not committed.
  ~OutputFiles();

  // A file the run reads; `what` names it in errors ("the clip", "--rig"). A path that does not
  // exist (yet) is ignored: reading it fails on its own.
  void addInput(const std::string& path, const std::string& what);
  // An output ("--csv"): OutputClash when it is an input or another output, or a folder;
  // WriteError when its folder is missing or not writable. Creates its temporary file and
  // returns the path to write to.
  std::string addOutput(const std::string& path, const std::string& what);
  // An output folder the run fills with files of its own ("--obj-sequence DIR"): OutputClash when
  // it exists already (a folder is neither replaced nor written into) or is another output;
  // WriteError as addOutput. Creates its temporary folder and returns its path; commit renames it
  // into place, and without a commit it is removed with everything written into it.
  std::string addOutputFolder(const std::string& path, const std::string& what);
  // The path to write an added output to (its temporary file or folder, or the path itself in place).
  const std::string& writePath(const std::string& path) const;
  // Runs `write(writePath(path))`; any exception it throws becomes a WriteError that names
  // `path` (not the temporary file) and keeps the reason.
  void write(const std::string& path, const std::function<void(const std::string& write_path)>& write) const;
  // Moves every output into place, in the order added; WriteError naming the file on failure.
  void commit();

 private:
  struct FileId {
    dev_t device = 0;
    ino_t inode = 0;
  };
  struct Input {
    std::string path, what;
    FileId id;
  };
  struct Output {
    std::string path, what;
    std::string target;      // where the file ends up: the path with its symbolic links resolved
    std::string write_path;  // the temporary file, or target when written in place
    bool in_place = false;
    bool is_folder = false;
    bool exists = false;  // target existed (then id is its file)
    FileId id;
    FileId folder;  // the target's folder, with name: the identity of a new file
    std::string name;
  };
  const Output& find(const std::string& path) const;
  // A new output's target, whether it exists (then *st is its status) and whether it is written
  // in place.
  Output describe(const std::string& path, const std::string& what, struct stat* st) const;
  // Sets o.folder to the target's folder and returns its path; WriteError when it is missing or
  // not a folder.
  std::string checkFolder(Output& o) const;
  // OutputClash when `o` is one of the inputs or another output.
  void checkClashes(const Output& o) const;

  std::vector<Input> inputs_;
  std::vector<Output> outputs_;
  bool committed_ = false;
};

}  // namespace core
}  // namespace mirror_mocap
