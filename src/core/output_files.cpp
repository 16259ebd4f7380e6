#include "mirror_mocap/core/output_files.h"

#include "mirror_mocap/core/image_codecs.h"

#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>

namespace mirror_mocap {
namespace core {

namespace fs = std::filesystem;

std::string systemReason() { return errno != 0 ? std::string(std::strerror(errno)) : std::string(); }

namespace {

std::string reasonOr(const std::string& fallback) {
  const std::string reason = systemReason();
  return reason.empty() ? fallback : reason;
}

std::string cannotWrite(const std::string& what, const std::string& path, const std::string& why) {
  return "cannot write " + what + " '" + path + "': " + why;
}

// The file's folder ("." for a bare name) and its name.
std::pair<std::string, std::string> splitPath(const std::string& path) {
  const fs::path p(path);
  const std::string folder = p.parent_path().string();
  return {folder.empty() ? std::string(".") : folder, p.filename().string()};
}

void replaceAll(std::string& text, const std::string& from, const std::string& to) {
  if (from.empty()) return;
  for (std::size_t at = text.find(from); at != std::string::npos; at = text.find(from, at + to.size()))
    text.replace(at, from.size(), to);
}

}  // namespace

std::ofstream openForWriting(const std::string& path, const std::string& what, bool binary) {
  errno = 0;
  std::ofstream out(path, binary ? std::ios::binary | std::ios::trunc : std::ios::trunc);
  if (!out) throw WriteError(cannotWrite(what, path, reasonOr("cannot be opened")));
  return out;
}

void closeWritten(std::ofstream& out, const std::string& path, const std::string& what) {
  if (!out) throw WriteError(cannotWrite(what, path, reasonOr("write failed")));
  errno = 0;
  out.close();
  if (!out) throw WriteError(cannotWrite(what, path, reasonOr("write failed")));
}

void writeImageFile(const std::string& path, const std::string& what, const cv::Mat& image, const std::string& format) {
  std::vector<unsigned char> bytes;
  bool ok = false;
  try {
    ok = encodeImage(format, image, bytes);
  } catch (const cv::Exception& e) {
    throw std::runtime_error("cannot encode " + what + " '" + path + "' as " + format + ": " + e.what());
  }
  if (!ok) throw std::runtime_error("cannot encode " + what + " '" + path + "' as " + format);
  writeFileBytes(path, what, std::string(bytes.begin(), bytes.end()));
}

void writeFileBytes(const std::string& path, const std::string& what, const std::string& bytes) {
  std::ofstream out = openForWriting(path, what, true);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  closeWritten(out, path, what);
}

OutputFiles::~OutputFiles() {
  for (const Output& o : outputs_) {
    if (o.in_place || committed_) continue;
    if (o.is_folder) {
      std::error_code ec;
      fs::remove_all(o.write_path, ec);
    } else {
      std::remove(o.write_path.c_str());
    }
  }
}

void OutputFiles::addInput(const std::string& path, const std::string& what) {
  struct stat st {};
  if (path.empty() || stat(path.c_str(), &st) != 0) return;
  const Input in{path, what, {st.st_dev, st.st_ino}};
  for (const Output& o : outputs_) {
    if (!o.in_place && o.exists && o.id.device == in.id.device && o.id.inode == in.id.inode) {
      throw OutputClash(o.what + " '" + o.path + "' is the same file as " + what + " '" + path +
                        "'; nothing was written (write to another name)");
    }
  }
  inputs_.push_back(in);
}

OutputFiles::Output OutputFiles::describe(const std::string& path, const std::string& what, struct stat* st) const {
  if (path.empty()) throw std::invalid_argument(what + ": empty file name");
  if (committed_) throw std::logic_error("OutputFiles: output added after commit");
  Output o;
  o.path = path;
  o.what = what;
  std::error_code ec;
  o.target = fs::weakly_canonical(fs::path(path), ec).string();  // symbolic links resolved
  if (ec || o.target.empty()) o.target = path;
  if (stat(o.target.c_str(), st) == 0) {
    o.exists = true;
    o.id = {st->st_dev, st->st_ino};
    o.in_place = !S_ISREG(st->st_mode) && !S_ISDIR(st->st_mode);
  }
  o.name = splitPath(o.target).second;
  return o;
}

std::string OutputFiles::checkFolder(Output& o) const {
  const std::string folder = splitPath(o.target).first;
  struct stat dir {};
  errno = 0;
  if (stat(folder.c_str(), &dir) != 0)
    throw WriteError(cannotWrite(o.what, o.path, "folder '" + folder + "': " + reasonOr("missing")));
  if (!S_ISDIR(dir.st_mode)) throw WriteError(cannotWrite(o.what, o.path, "'" + folder + "' is not a folder"));
  o.folder = {dir.st_dev, dir.st_ino};
  return folder;
}

void OutputFiles::checkClashes(const Output& o) const {
  const auto clash = [&](const std::string& other_what, const std::string& other_path) {
    throw OutputClash(o.what + " '" + o.path + "' is the same file as " + other_what + " '" + other_path +
                      "'; nothing was written (write to another name)");
  };
  for (const Input& in : inputs_) {
    if (o.exists && in.id.device == o.id.device && in.id.inode == o.id.inode) clash(in.what, in.path);
  }
  for (const Output& other : outputs_) {
    if (other.in_place) continue;
    const bool same = o.exists ? other.exists && other.id.device == o.id.device && other.id.inode == o.id.inode
                               : !other.exists && other.folder.device == o.folder.device &&
                                     other.folder.inode == o.folder.inode && other.name == o.name;
    if (same) clash(other.what, other.path);
  }
}

std::string OutputFiles::addOutput(const std::string& path, const std::string& what) {
  struct stat st {};
  Output o = describe(path, what, &st);
  if (o.exists && S_ISDIR(st.st_mode)) throw OutputClash(what + " '" + path + "' is a folder, not a file");
  if (o.in_place) {
    o.write_path = o.target;
    outputs_.push_back(o);
    return outputs_.back().write_path;
  }
  const std::string folder = checkFolder(o);
  checkClashes(o);
  // The temporary file beside the target, so that the rename stays on one file system.
  std::string temp = (fs::path(folder) / (o.name + ".tmp-XXXXXX")).string();
  errno = 0;
  const int fd = mkstemp(temp.data());
  if (fd < 0) throw WriteError(cannotWrite(what, path, reasonOr("cannot create a file in '" + folder + "'")));
  // mkstemp makes the file private (0600); the output gets the mode of the file it replaces,
  // or the one a new file would get.
  mode_t mode = 0;
  if (o.exists) {
    mode = st.st_mode & 07777;
  } else {
    const mode_t mask = umask(0);
    umask(mask);
    mode = 0666 & ~mask;
  }
  fchmod(fd, mode);
  close(fd);
  o.write_path = temp;
  outputs_.push_back(o);
  return outputs_.back().write_path;
}

std::string OutputFiles::addOutputFolder(const std::string& path, const std::string& what) {
  struct stat st {};
  Output o = describe(path, what, &st);
  if (o.exists) {
    throw OutputClash(what + " '" + path + "' exists already; nothing was written (give a folder that does not exist)");
  }
  const std::string folder = checkFolder(o);
  checkClashes(o);
  o.is_folder = true;
  std::string temp = (fs::path(folder) / (o.name + ".tmp-XXXXXX")).string();
  errno = 0;
  if (mkdtemp(temp.data()) == nullptr) {
    throw WriteError(cannotWrite(what, path, reasonOr("cannot create a folder in '" + folder + "'")));
  }
  // mkdtemp makes the folder private (0700); it gets the mode a new folder would get.
  const mode_t mask = umask(0);
  umask(mask);
  chmod(temp.c_str(), 0777 & ~mask);
  o.write_path = temp;
  outputs_.push_back(o);
  return outputs_.back().write_path;
}

const OutputFiles::Output& OutputFiles::find(const std::string& path) const {
  for (const Output& o : outputs_) {
    if (o.path == path) return o;
  }
  throw std::logic_error("OutputFiles: '" + path + "' was not added as an output");
}

const std::string& OutputFiles::writePath(const std::string& path) const { return find(path).write_path; }

void OutputFiles::write(const std::string& path, const std::function<void(const std::string&)>& write) const {
  const Output& o = find(path);
  try {
    write(o.write_path);
  } catch (const std::exception& e) {
    std::string message = e.what();
    replaceAll(message, o.write_path, o.path);
    if (message.find(o.path) == std::string::npos) message = cannotWrite(o.what, o.path, message);
    throw WriteError(message);
  }
}

void OutputFiles::commit() {
  for (const Output& o : outputs_) {
    if (o.in_place) continue;
    errno = 0;
    if (std::rename(o.write_path.c_str(), o.target.c_str()) != 0) {
      const std::string reason = reasonOr("rename failed");
      throw WriteError(cannotWrite(o.what, o.path, reason));
    }
  }
  committed_ = true;
}

}  // namespace core
}  // namespace mirror_mocap
