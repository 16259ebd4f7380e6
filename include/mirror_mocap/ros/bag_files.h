// Bags read and written with errors a user can act on: each names the file, and the topic and
// stamp where there is one; an unindexed or cut-off bag comes with the hint to `rosbag reindex`
// it; a bag being written never ends the program from its destructor (rosbag::Bag closes itself
// there, and a close that fails, on a full disk, would throw out of the destructor).
#pragma once

#include <rosbag/bag.h>
#include <rosbag/exceptions.h>
#include <ros/time.h>

#include <cerrno>
#include <memory>
#include <stdexcept>
#include <string>

namespace mirror_mocap {

// The message for an error while opening or reading bag `path` ("the clip"), with the hint to
// reindex it when the error says the bag's index is missing or its end cut off.
std::string bagReadError(const std::string& what, const std::string& path, const std::exception& error);

// Opens a bag for reading; std::runtime_error with bagReadError's message when it cannot.
void openBagForReading(rosbag::Bag& bag, const std::string& path, const std::string& what);

// The stamp on `topic` cannot be stored in a bag (rosbag refuses times before ros::TIME_MIN, and
// a zero stamp means "no time"): std::runtime_error naming the topic and the stamp.
void requireBagTime(const ros::Time& time, const std::string& topic);

class BagWriter {
 public:
  // Creates `write_path` (uncompressed chunks); `name` and `what` ("--out", the results bag)
  // name the file in errors: the file the user asked for, which write_path may stand in for.
  BagWriter(const std::string& write_path, const std::string& name, const std::string& what);
  BagWriter(const BagWriter&) = delete;
  BagWriter& operator=(const BagWriter&) = delete;
  ~BagWriter();

  // core::WriteError naming the file, the topic and the reason when the message cannot be written.
  template <class T>
  void write(const std::string& topic, const ros::Time& time, const T& message) {
    requireBagTime(time, topic);
    errno = 0;
    try {
      bag_->write(topic, time, message);
    } catch (const rosbag::BagException& e) {
      fail("writing " + topic + " at " + std::to_string(time.toSec()) + " s", e);
    }
  }
  // Writes the bag's index and closes the file (core::WriteError when that fails).
  void close();

 private:
  [[noreturn]] void fail(const std::string& doing, const std::exception& error);

  std::unique_ptr<rosbag::Bag> bag_;
  std::string name_, what_;
};

}  // namespace mirror_mocap
