// Per-nodelet frame statistics for diagnostic_updater: input rate (over a real-time window),
// processing time per frame, skipped frames counted by reason, and a watchdog that turns the
// status stale when input stops. Not thread-safe: call under the nodelet's own lock.
#pragma once

#include <diagnostic_updater/DiagnosticStatusWrapper.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdio>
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
    while (arrivals_.size() > 2 && now - arrivals_.front() > kRateWindow) arrivals_.pop_front();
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

  // Input rate over the last kRateWindow seconds of real time, up to now: it falls to 0 when the
  // input stops, however long ago the last frame came.
  double rate(Clock::time_point now = Clock::now()) const {
    const Clock::time_point since = now - kRateWindow;
    auto first = std::lower_bound(arrivals_.begin(), arrivals_.end(), since);
    const std::size_t n = static_cast<std::size_t>(arrivals_.end() - first);
    if (n < 2) return 0.0;
    const double span = std::chrono::duration<double>(arrivals_.back() - *first).count();
    const double to_now = std::chrono::duration<double>(now - *first).count();
    if (!(span > 0.0)) return 0.0;
    // While frames keep coming, over the arrivals; once the next is overdue (two periods), up to
    // now, so that the rate decays as the silence grows.
    const double period = span / (n - 1);
    return (n - 1) / (to_now - span > 2.0 * period ? to_now : span);
  }
  // Seconds since the last input frame; negative before the first.
  double secondsSinceInput(Clock::time_point now = Clock::now()) const {
    return arrivals_.empty() ? -1.0 : std::chrono::duration<double>(now - arrivals_.back()).count();
  }

  // The watchdog: raises the status to WARN after warn_after seconds without input and to ERROR
  // after error_after ("no input for N s"), once input has come (before that the nodelet's own
  // "waiting" status stands). Call after the status's own summary, from a timer-driven update.
  void addStaleness(diagnostic_updater::DiagnosticStatusWrapper& status, double warn_after = kStaleWarnAfter,
                    double error_after = kStaleErrorAfter) const {
    const double idle = secondsSinceInput();
    status.addf("seconds since the last input", "%.1f", idle);
    if (idle < 0.0 || idle < warn_after) return;
    char text[64];
    std::snprintf(text, sizeof text, "no input for %.0f s", std::floor(idle));
    status.mergeSummary(idle >= error_after ? diagnostic_msgs::DiagnosticStatus::ERROR : diagnostic_msgs::DiagnosticStatus::WARN,
                        text);
  }

  void addTo(diagnostic_updater::DiagnosticStatusWrapper& status) const {
    status.addf("input rate (Hz)", "%.2f", rate());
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
  static constexpr std::chrono::seconds kRateWindow{5};
  static constexpr double kStaleWarnAfter = 2.0, kStaleErrorAfter = 5.0;  // seconds without input
  std::deque<Clock::time_point> arrivals_;
  std::uint64_t received_ = 0, processed_ = 0, skipped_ = 0;
  double last_seconds_ = 0.0, mean_seconds_ = 0.0, max_seconds_ = 0.0;
  std::map<std::string, std::uint64_t> skipped_by_reason_;
};

}  // namespace mirror_mocap
