// What a nodelet does with a message stamped at or before the last one it used: the one policy for
// every input whose consumer resets on time going back (head-pose filter, tracker, depth gate).
//
//   - Restart (a bag loop, a replay, a restarted camera): the consumer resets and uses the message.
//     Either the clock went back too (ros::Time::now(), i.e. /clock under use_sim_time: rosbag
//     play --clock --loop), or the stream itself carries on from the earlier time: kConfirmMessages
//     messages in a row, each later than the one before and all at or before the last used one
//     (the ones before the last of them are dropped).
//   - Stray (a single out-of-order or duplicated message): dropped and counted; the stream goes on
//     as if it had not come. One packet cannot reset the graph.
// Not thread-safe: call under the nodelet's own lock.
#pragma once

#include <diagnostic_updater/DiagnosticStatusWrapper.h>
#include <ros/time.h>

#include <cstdint>
#include <string>

namespace mirror_mocap {

class StampOrderGuard {
 public:
  enum class Verdict { InOrder, Stray, Restart };
  static constexpr int kConfirmMessages = 3;

  explicit StampOrderGuard(int confirm_messages = kConfirmMessages) : confirm_(confirm_messages < 1 ? 1 : confirm_messages) {}

  // stamp: the message's header stamp; clock: ros::Time::now() when it arrived.
  Verdict check(const ros::Time& stamp, const ros::Time& clock) {
    if (!has_last_ || stamp > last_stamp_) {
      pending_ = 0;  // any held-back messages were strays after all
      accept(stamp, clock);
      return Verdict::InOrder;
    }
    if (clock < last_clock_) {  // the clock went back with the stamps: a new pass of a recording
      pending_ = 0;
      accept(stamp, clock);
      ++restarts_;
      return Verdict::Restart;
    }
    if (pending_ > 0 && stamp > pending_stamp_) {
      ++pending_;
    } else {
      pending_ = 1;
    }
    pending_stamp_ = stamp;
    if (pending_ >= confirm_) {
      pending_ = 0;
      accept(stamp, clock);
      ++restarts_;
      return Verdict::Restart;
    }
    ++dropped_;
    return Verdict::Stray;
  }

  // A new stream from scratch (e.g. the consumer was reset for another reason).
  void clear() {
    has_last_ = false;
    pending_ = 0;
  }

  std::uint64_t dropped() const { return dropped_; }
  std::uint64_t restarts() const { return restarts_; }

  void addTo(diagnostic_updater::DiagnosticStatusWrapper& status, const std::string& topic) const {
    status.add("out-of-order messages dropped (" + topic + ")", dropped_);
    status.add("time jumps back taken as restarts (" + topic + ")", restarts_);
  }

 private:
  void accept(const ros::Time& stamp, const ros::Time& clock) {
    has_last_ = true;
    last_stamp_ = stamp;
    last_clock_ = clock;
  }

  int confirm_;
  bool has_last_ = false;
  ros::Time last_stamp_, last_clock_, pending_stamp_;
  int pending_ = 0;
  std::uint64_t dropped_ = 0, restarts_ = 0;
};

}  // namespace mirror_mocap
