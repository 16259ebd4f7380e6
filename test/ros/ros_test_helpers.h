// Helpers the rostests share: waiting for a condition in wall time, spinning until a graph's
// results arrived, collecting a topic's messages, and main() with a spinner.
#pragma once

#include <gtest/gtest.h>
#include <ros/ros.h>

#include <boost/shared_ptr.hpp>
#include <boost/thread/mutex.hpp>

#include <functional>
#include <string>
#include <vector>

namespace mirror_mocap_test {

// Until `done` holds, `seconds` of wall time have passed or ROS shuts down, checking every `poll`
// seconds; for tests whose callbacks run on a spinner of their own (ros::AsyncSpinner, a
// nodelet::Loader). Returns done() at the end.
inline bool waitFor(const std::function<bool()>& done, double seconds, double poll = 0.01) {
  const ros::WallTime end = ros::WallTime::now() + ros::WallDuration(seconds);
  while (ros::ok() && ros::WallTime::now() < end) {
    if (done()) return true;
    ros::WallDuration(poll).sleep();
  }
  return done();
}

// The same for tests without a spinner: the global callback queue is run between the checks.
inline bool spinUntil(const std::function<bool()>& done, double seconds, double poll = 0.001) {
  return waitFor(
      [&] {
        ros::spinOnce();
        return done();
      },
      seconds, poll);
}

// For the tests of a whole launched graph (track_launch*), whose callbacks run only while they
// wait: the global callback queue is spun on `threads` threads until `done` holds or `seconds` of
// wall time have passed (checked every `poll` seconds), then `settle` seconds more, so that what
// was published by then arrives too. Returns done() at the end of the wait.
inline bool spinUntilResults(const std::function<bool()>& done, double seconds, double settle = 0.0, double poll = 0.2,
                             int threads = 2) {
  ros::AsyncSpinner spinner(threads);
  spinner.start();
  const bool arrived = waitFor(done, seconds, poll);
  if (settle > 0.0) ros::WallDuration(settle).sleep();
  spinner.stop();
  return arrived;
}

// Every message of one type on one topic, in order of arrival.
template <class M>
struct Inbox {
  boost::mutex mutex;
  std::vector<boost::shared_ptr<const M>> messages;
  ros::Subscriber sub;
  Inbox(ros::NodeHandle& nh, const std::string& topic) {
    sub = nh.subscribe<M>(topic, 1000, [this](const boost::shared_ptr<const M>& m) {
      boost::mutex::scoped_lock lock(mutex);
      messages.push_back(m);
    });
  }
  std::vector<boost::shared_ptr<const M>> all() {
    boost::mutex::scoped_lock lock(mutex);
    return messages;
  }
  std::size_t size() {
    boost::mutex::scoped_lock lock(mutex);
    return messages.size();
  }
};

// The main() of a rostest whose callbacks run on an AsyncSpinner of `threads` threads.
inline int runTestsWithSpinner(int argc, char** argv, const std::string& node_name, int threads = 2) {
  ::testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, node_name);
  ros::AsyncSpinner spinner(threads);
  spinner.start();
  const int result = RUN_ALL_TESTS();
  spinner.stop();
  ros::shutdown();
  return result;
}

}  // namespace mirror_mocap_test
