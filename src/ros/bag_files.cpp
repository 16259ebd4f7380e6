#include "mirror_mocap/ros/bag_files.h"

#include <fcntl.h>
#include <unistd.h>

#include <sstream>

#include "mirror_mocap/core/output_files.h"

namespace mirror_mocap {

std::string bagReadError(const std::string& what, const std::string& path, const std::exception& error) {
  std::string message = "cannot read " + what + " '" + path + "': " + error.what();
  const std::string text = error.what();
  // rosbag's words for a bag without its index (a recording that was not closed) or whose last
  // chunk or index is cut off (a copy that stopped early).
  const bool unindexed = dynamic_cast<const rosbag::BagUnindexedException*>(&error) != nullptr ||
                         text.find("unindexed") != std::string::npos || text.find("Unindexed") != std::string::npos;
  const bool cut_off = dynamic_cast<const rosbag::BagFormatException*>(&error) != nullptr ||
                       text.find("Error reading") != std::string::npos || text.find("truncated") != std::string::npos ||
                       text.find("reading past") != std::string::npos;
  if (unindexed || cut_off) {
    message += " (the bag looks " + std::string(unindexed ? "unindexed" : "truncated or damaged") +
               ", as a recording that was cut off; 'rosbag reindex " + path + "' rebuilds its index)";
  }
  return message;
}

void openBagForReading(rosbag::Bag& bag, const std::string& path, const std::string& what) {
  try {
    bag.open(path, rosbag::bagmode::Read);
  } catch (const rosbag::BagException& e) {
    throw std::runtime_error(bagReadError(what, path, e));
  }
}

void requireBagTime(const ros::Time& time, const std::string& topic) {
  if (time >= ros::TIME_MIN) return;
  std::ostringstream text;
  text << "the message on " << topic << " has stamp " << time.toSec() << " s (zero means 'no time'); a bag holds stamps from "
       << ros::TIME_MIN.toSec() << " s on";
  throw std::runtime_error(text.str());
}

BagWriter::BagWriter(const std::string& write_path, const std::string& name, const std::string& what)
    : bag_(std::make_unique<rosbag::Bag>()), name_(name), what_(what) {
  errno = 0;
  try {
    bag_->open(write_path, rosbag::bagmode::Write);
  } catch (const rosbag::BagException& e) {
    // Its destructor would write to the file again and throw out of itself: it is let go.
    (void)bag_.release();
    fail("creating it", e);
  }
  // rosbag truncates the file it opens (OutputFiles made it already), and ext4 then writes a file
  // truncated to nothing back to disk when it is closed (auto_da_alloc), so that closing a large
  // results bag would wait for the disk. The first close after the truncation does it, and this one
  // finds the file still empty.
  const int descriptor = ::open(write_path.c_str(), O_RDONLY | O_CLOEXEC);
  if (descriptor >= 0) ::close(descriptor);
}

BagWriter::~BagWriter() {
  if (!bag_ || !bag_->isOpen()) return;
  try {
    bag_->close();
  } catch (...) {
    // rosbag::Bag's destructor would close it again and throw out of itself, ending the program:
    // the object is let go instead (the program is reporting an error; its file is removed).
    (void)bag_.release();
  }
}

void BagWriter::close() {
  errno = 0;
  try {
    bag_->close();
  } catch (const rosbag::BagException& e) {
    fail("closing it", e);
  }
}

void BagWriter::fail(const std::string& doing, const std::exception& error) {
  // The system's reason where rosbag failed in a system call (it does not say why itself).
  const bool io = dynamic_cast<const rosbag::BagIOException*>(&error) != nullptr;
  const std::string reason = io ? core::systemReason() : std::string();
  throw core::WriteError("cannot write " + what_ + " '" + name_ + "' (" + doing + "): " + error.what() +
                         (reason.empty() ? "" : " (" + reason + ")"));
}

}  // namespace mirror_mocap
