// A nodelet that cannot start (an invalid parameter or configuration file) subscribes to nothing;
// this keeps reporting why on /diagnostics at ERROR, so that a monitor sees the stage is down and
// the reason, not just silence.
#pragma once

#include <diagnostic_msgs/DiagnosticStatus.h>
#include <diagnostic_updater/diagnostic_updater.h>
#include <ros/ros.h>

#include <memory>
#include <string>

namespace mirror_mocap {

class StartupFailure {
 public:
  // Publishes an ERROR status `task` with `message` now and every second from then on.
  void report(ros::NodeHandle& nh, ros::NodeHandle& pnh, const std::string& node_name, const std::string& task,
              const std::string& message) {
    message_ = message;
    updater_ = std::make_unique<diagnostic_updater::Updater>(nh, pnh, node_name);
    updater_->setHardwareID("none");
    updater_->add(task, [this](diagnostic_updater::DiagnosticStatusWrapper& status) {
      status.summary(diagnostic_msgs::DiagnosticStatus::ERROR, "not started: " + message_);
    });
    updater_->force_update();
    // Repeated: subscribers that connect later (a monitor, rqt) still get it.
    timer_ = nh.createWallTimer(ros::WallDuration(1.0), [this](const ros::WallTimerEvent&) { updater_->force_update(); });
  }

 private:
  std::string message_;
  std::unique_ptr<diagnostic_updater::Updater> updater_;
  ros::WallTimer timer_;
};

}  // namespace mirror_mocap
