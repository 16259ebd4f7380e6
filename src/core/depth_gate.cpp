#include "mirror_mocap/core/depth_gate.h"

#include <cmath>

namespace mirror_mocap {
namespace core {

std::size_t DepthGateFeedback::feed(const MarkerFrame& markers, const Eigen::Isometry3d& camera_from_head, double stamp,
                                    const PreviousPose* previous, CandidateTriangulator& triangulator) {
  Eigen::Isometry3d previous_camera_from_head = Eigen::Isometry3d::Identity();
  double dt = 0.0;  // to the previous head pose; 0: the prior does not move
  if (previous && previous->seconds_before > 0.0 && previous->seconds_before <= triangulator.options().depth_gate_max_age) {
    previous_camera_from_head = previous->camera_from_head;
    dt = previous->seconds_before;
  }
  const std::size_t facial = depthPriorPoints(markers, camera_from_head, previous_camera_from_head, dt, &points_, &velocities_);
  triangulator.setDepthPrior(points_, velocities_, stamp, facial);
  return facial;
}

std::size_t DepthGateFeedback::feedInOrder(const MarkerFrame& markers, const Eigen::Isometry3d* camera_from_head, double stamp,
                                           CandidateTriangulator& triangulator) {
  if (!camera_from_head) {
    if (!(stamp > last_stamp_)) reset();  // time went back
    points_.clear();
    velocities_.clear();
    triangulator.setDepthPrior(points_, velocities_, stamp, 0);
    return 0;
  }
  PreviousPose previous;
  previous.camera_from_head = last_camera_from_head_;
  previous.seconds_before = stamp - last_stamp_;  // NaN without a last pose: not used
  const std::size_t facial = feed(markers, *camera_from_head, stamp, &previous, triangulator);
  last_camera_from_head_ = *camera_from_head;
  last_stamp_ = stamp;
  return facial;
}

}  // namespace core
}  // namespace mirror_mocap
