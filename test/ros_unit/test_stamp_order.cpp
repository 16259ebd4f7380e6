// The stamp-order policy every resetting nodelet uses (stamp_order.h) and the diagnostics
// watchdog (frame_statistics.h), on fake message stamps and clocks: a single stray old stamp
// changes nothing but the counter; a bag loop (the clock going back, or the stream carrying on
// from the earlier time) is a restart; the input rate decays and the status goes stale when
// input stops.
#include <gtest/gtest.h>

#include <thread>

#include "mirror_mocap/ros/frame_statistics.h"
#include "mirror_mocap/ros/stamp_order.h"

using mirror_mocap::FrameStatistics;
using mirror_mocap::StampOrderGuard;
using Verdict = StampOrderGuard::Verdict;

namespace {
ros::Time at(double seconds) { return ros::Time(seconds); }
}  // namespace

TEST(StampOrder, ASingleStrayIsDroppedAndCountedOnly) {
  StampOrderGuard guard;
  for (int f = 0; f < 100; ++f) ASSERT_EQ(guard.check(at(100.0 + f / 30.0), at(1000.0 + f / 30.0)), Verdict::InOrder);
  // Stamp 0 (and a duplicate of the last stamp): strays; the clock runs on.
  EXPECT_EQ(guard.check(at(0.0), at(1003.40)), Verdict::Stray);
  EXPECT_EQ(guard.check(at(100.0 + 99 / 30.0), at(1003.41)), Verdict::Stray);
  EXPECT_EQ(guard.dropped(), 2u);
  EXPECT_EQ(guard.restarts(), 0u);
  // The stream goes on as if they had not come.
  for (int f = 100; f < 110; ++f) EXPECT_EQ(guard.check(at(100.0 + f / 30.0), at(1000.0 + f / 30.0)), Verdict::InOrder);
  // Strays between in-order messages never add up to a restart.
  for (int k = 0; k < 10; ++k) {
    EXPECT_EQ(guard.check(at(1.0 + k), at(1004.0 + k)), Verdict::Stray);
    EXPECT_EQ(guard.check(at(104.0 + k), at(1004.0 + k + 0.01)), Verdict::InOrder);
  }
  EXPECT_EQ(guard.restarts(), 0u);
  EXPECT_EQ(guard.dropped(), 12u);
}

TEST(StampOrder, ABagLoopWithTheClockIsARestartAtOnce) {
  StampOrderGuard guard;
  for (int f = 0; f < 60; ++f) ASSERT_EQ(guard.check(at(100.0 + f / 30.0), at(100.0 + f / 30.0)), Verdict::InOrder);
  // rosbag play --clock --loop: /clock and the stamps go back together.
  EXPECT_EQ(guard.check(at(100.0), at(100.0)), Verdict::Restart);
  EXPECT_EQ(guard.check(at(100.0 + 1 / 30.0), at(100.0 + 1 / 30.0)), Verdict::InOrder);
  EXPECT_EQ(guard.restarts(), 1u);
  EXPECT_EQ(guard.dropped(), 0u);
}

TEST(StampOrder, AStreamCarryingOnFromAnEarlierTimeIsARestart) {
  StampOrderGuard guard;
  for (int f = 0; f < 60; ++f) ASSERT_EQ(guard.check(at(100.0 + f / 30.0), at(500.0 + f / 30.0)), Verdict::InOrder);
  // The stamps restart from 100 s while the clock runs on (a replay on wall time): the first
  // kConfirmMessages - 1 are held back, the next is the restart.
  double clock = 503.0;
  for (int f = 0; f + 1 < StampOrderGuard::kConfirmMessages; ++f)
    EXPECT_EQ(guard.check(at(100.0 + f / 30.0), at(clock += 0.033)), Verdict::Stray) << f;
  EXPECT_EQ(guard.check(at(100.0 + (StampOrderGuard::kConfirmMessages - 1) / 30.0), at(clock += 0.033)), Verdict::Restart);
  EXPECT_EQ(guard.check(at(100.0 + StampOrderGuard::kConfirmMessages / 30.0), at(clock += 0.033)), Verdict::InOrder);
  EXPECT_EQ(guard.restarts(), 1u);
  // Old messages that do not carry on (not increasing) are not a restart.
  StampOrderGuard other;
  other.check(at(200.0), at(1.0));
  for (int k = 0; k < 10; ++k) EXPECT_EQ(other.check(at(50.0), at(1.0 + k)), Verdict::Stray);
  EXPECT_EQ(other.restarts(), 0u);
}

TEST(FrameStatisticsWatchdog, RateDecaysAndStatusGoesStaleWhenInputStops) {
  FrameStatistics stats;
  diagnostic_updater::DiagnosticStatusWrapper waiting;
  waiting.summary(diagnostic_msgs::DiagnosticStatus::WARN, "no candidates received yet");
  stats.addStaleness(waiting);
  EXPECT_EQ(waiting.message, "no candidates received yet") << "before any input the nodelet's own status stands";

  for (int k = 0; k < 20; ++k) {
    stats.received();
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  const FrameStatistics::Clock::time_point last = FrameStatistics::Clock::now();
  const double flowing = stats.rate(last);
  EXPECT_GT(flowing, 20.0);
  EXPECT_LT(flowing, 60.0);
  diagnostic_updater::DiagnosticStatusWrapper ok;
  ok.summary(diagnostic_msgs::DiagnosticStatus::OK, "measured");
  stats.addStaleness(ok);
  EXPECT_EQ(ok.level, diagnostic_msgs::DiagnosticStatus::OK) << ok.message;

  // No input for a while: the rate falls, and after 6 s none is left in the window.
  EXPECT_LT(stats.rate(last + std::chrono::seconds(3)), flowing / 4.0);
  EXPECT_EQ(stats.rate(last + std::chrono::seconds(6)), 0.0);
  // The watchdog itself reads the real clock: wait past the WARN threshold.
  std::this_thread::sleep_for(std::chrono::milliseconds(2100));
  diagnostic_updater::DiagnosticStatusWrapper stale;
  stale.summary(diagnostic_msgs::DiagnosticStatus::OK, "measured");
  stats.addStaleness(stale);
  EXPECT_EQ(stale.level, diagnostic_msgs::DiagnosticStatus::WARN) << stale.message;
  EXPECT_NE(stale.message.find("no input for 2 s"), std::string::npos) << stale.message;
  stats.received();
  diagnostic_updater::DiagnosticStatusWrapper back;
  back.summary(diagnostic_msgs::DiagnosticStatus::OK, "measured");
  stats.addStaleness(back);
  EXPECT_EQ(back.level, diagnostic_msgs::DiagnosticStatus::OK) << back.message;
}
