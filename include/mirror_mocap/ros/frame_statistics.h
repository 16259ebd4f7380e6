// Per-nodelet frame statistics for diagnostic_updater: input rate, processing time per frame and
// skipped frames counted by reason. Not thread-safe: call under the nodelet's own lock.
#pragma once

#include <diagnostic_updater/DiagnosticStatusWrapper.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cstdint>
#include <deque>
#include <map>
#include <string>

namespace mirror_mocap {

class FrameStatistics {
 public:
  using Clock = std::chrono::steady_clock;

  // An input frame arrived (call first in the callback, also for frames that are then skipped).
  void received() {
    const Clock::time_point now = Clock::now();
    arrivals_.push_back(now);
    // The rate is taken over the last few seconds of arrivals.
    while (arrivals_.size() > 2 && now - arrivals_.front() > std::chrono::seconds(5)) arrivals_.pop_front();
    ++received_;
  }
  // A frame was processed and published; seconds of work it took.
  void processed(double seconds) {
    ++processed_;
    last_seconds_ = seconds;
    max_seconds_ = std::max(max_seconds_, seconds);
    mean_seconds_ = processed_ == 1 ? seconds : mean_seconds_ + (seconds - mean_seconds_) / std::min<double>(processed_, 100.0);
  }
  // A frame was skipped. Reasons are grouped with their numbers blanked ("image size #x#..."), so
  // that the same fault counts under one key.
  void skipped(const std::string& topic, const std::string& reason) {
    std::string key = topic + ": ";
    bool in_number = false;
    for (char c : reason) {
      const bool digit = std::isdigit(static_cast<unsigned char>(c)) || (in_number && c == '.');
      if (digit && !in_number) key += '#';
      if (!digit) key += c;
      in_number = digit;
    }
    if (skipped_by_reason_.size() >= kMaxReasons && !skipped_by_reason_.count(key)) key = "other reasons";
    ++skipped_by_reason_[key];
    ++skipped_;
  }

  std::uint64_t skippedFrames() const { return skipped_; }

  void addTo(diagnostic_updater::DiagnosticStatusWrapper& status) const {
    double rate = 0.0;
    if (arrivals_.size() >= 2) {
      const double span = std::chrono::duration<double>(arrivals_.back() - arrivals_.front()).count();
      if (span > 0.0) rate = (arrivals_.size() - 1) / span;
    }
    status.addf("input rate (Hz)", "%.2f", rate);
    status.add("frames received", received_);
    status.add("frames processed", processed_);
    status.addf("processing time per frame, last (ms)", "%.3f", 1e3 * last_seconds_);
    status.addf("processing time per frame, mean (ms)", "%.3f", 1e3 * mean_seconds_);
    status.addf("processing time per frame, max (ms)", "%.3f", 1e3 * max_seconds_);
    status.add("frames skipped", skipped_);
    for (const auto& entry : skipped_by_reason_) status.add("skipped: " + entry.first, entry.second);
  }

 private:
  static constexpr std::size_t kMaxReasons = 16;
  std::deque<Clock::time_point> arrivals_;
  std::uint64_t received_ = 0, processed_ = 0, skipped_ = 0;
  double last_seconds_ = 0.0, mean_seconds_ = 0.0, max_seconds_ = 0.0;
  std::map<std::string, std::uint64_t> skipped_by_reason_;
};

}  // namespace mirror_mocap
