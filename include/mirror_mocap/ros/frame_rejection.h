// One way for every nodelet to skip an input frame it cannot use: the frame is counted under its
// reason (FrameStatistics), the reason is kept as the nodelet's last error for its diagnostics
// ("topic: reason") until a good frame clears it, and the line to log is handed back throttled
// per reason (not per call site), so that a new kind of problem is logged at once. The nodelet
// logs the line itself (NODELET_ERROR names the nodelet) and, when the error changed, publishes
// its diagnostics at once. Not thread-safe: call under the nodelet's own lock.
#pragma once

#include <ros/time.h>

#include <cstdint>
#include <map>
#include <string>

#include "mirror_mocap/ros/frame_statistics.h"

namespace mirror_mocap {

class FrameRejection {
 public:
  struct Verdict {
    bool log = false;      // log `message` now (the reason was not logged within the log period)
    bool changed = false;  // the last error differs from before: publish the diagnostics at once
    std::string message;   // "topic T: reason; frame skipped"
  };

  // A reason is logged at most once every `log_period` seconds (wall time).
  explicit FrameRejection(double log_period = 5.0) : log_period_(log_period) {}

  // A frame on `topic` skipped for `reason`: counted in `stats` under `counted_as` (default: the
  // reason; a shorter key where the reason holds details, such as a frame id, that would split
  // the count).
  Verdict reject(FrameStatistics& stats, const std::string& topic, const std::string& reason,
                 const std::string& counted_as = std::string()) {
    ++rejected_;
    stats.skipped(topic, counted_as.empty() ? reason : counted_as);
    return report(topic, reason);
  }
  // A problem on `topic` that is not a frame (e.g. a missing camera_info): kept and logged alike,
  // not counted.
  Verdict report(const std::string& topic, const std::string& reason) {
    Verdict v;
    const std::string error = topic + ": " + reason;
    v.changed = error != last_error_;
    last_error_ = error;
    const ros::WallTime now = ros::WallTime::now();
    if (last_logged_.size() > 100) last_logged_.clear();
    ros::WallTime& last = last_logged_[error];
    v.log = last.isZero() || (now - last).toSec() >= log_period_;
    if (v.log) last = now;
    v.message = "topic " + error + "; frame skipped";
    return v;
  }
  // A good frame: the last error is cleared. Returns whether there was one (the nodelet recovered).
  bool clear() {
    const bool had_error = !last_error_.empty();
    last_error_.clear();
    return had_error;
  }

  const std::string& lastError() const { return last_error_; }  // empty while the input is good
  std::uint64_t rejected() const { return rejected_; }          // frames skipped

 private:
  double log_period_;
  std::string last_error_;
  std::uint64_t rejected_ = 0;
  std::map<std::string, ros::WallTime> last_logged_;  // error -> when last logged
};

}  // namespace mirror_mocap
