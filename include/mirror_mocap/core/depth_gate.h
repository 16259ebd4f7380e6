// The depth gate's feedback, written once for core::Pipeline and the triangulation nodelet: the
// markers tracked in one frame (head frame), placed in the camera frame through that frame's head
// pose and moved on with the head's motion since the head pose before it (when that one is recent:
// within depth_gate_max_age), bound the next frames' triangulation in depth
// (CandidateTriangulator::setDepthPrior, depthPriorPoints).
#pragma once

#include <Eigen/Geometry>

#include <cstddef>
#include <limits>
#include <vector>

#include "mirror_mocap/core/triangulation.h"
#include "mirror_mocap/core/types.h"

namespace mirror_mocap {
namespace core {

class DepthGateFeedback {
 public:
  // The head pose (camera <- head) of the frame before, `seconds_before` the markers' frame.
  struct PreviousPose {
    Eigen::Isometry3d camera_from_head = Eigen::Isometry3d::Identity();
    double seconds_before = 0.0;
  };

  // Gives `triangulator` the prior of `markers` (head frame) of the frame at `stamp`, whose head
  // pose is camera_from_head; `previous` (nullptr: none) moves it with the head when
  // 0 < seconds_before <= depth_gate_max_age. Returns how many markers of the prior are facial.
  std::size_t feed(const MarkerFrame& markers, const Eigen::Isometry3d& camera_from_head, double stamp,
                   const PreviousPose* previous, CandidateTriangulator& triangulator);

  // For frames fed in stamp order (core::Pipeline): the previous pose is the last one fed here.
  // camera_from_head nullptr: the head was lost in this frame, the prior is empty, and the last
  // pose stays for the next frame unless time went back.
  std::size_t feedInOrder(const MarkerFrame& markers, const Eigen::Isometry3d* camera_from_head, double stamp,
                          CandidateTriangulator& triangulator);
  // Forgets the last pose (feedInOrder).
  void reset() { last_stamp_ = std::numeric_limits<double>::quiet_NaN(); }

 private:
  std::vector<Eigen::Vector3d> points_;      // scratch: the prior, camera frame
  std::vector<Eigen::Vector3d> velocities_;  // scratch: their velocities under the head's motion
  Eigen::Isometry3d last_camera_from_head_ = Eigen::Isometry3d::Identity();
  double last_stamp_ = std::numeric_limits<double>::quiet_NaN();  // NaN: no last pose
};

}  // namespace core
}  // namespace mirror_mocap
