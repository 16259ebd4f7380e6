// Core structs <-> messages round trips, and camera_info validation.
#include <gtest/gtest.h>

#include <cmath>

#include "mirror_mocap/ros/conversions.h"

using namespace mirror_mocap;

TEST(Conversions, BlobsRoundTrip) {
  core::BlobFrame f;
  f.frame = 7;
  f.image_width = 720;
  f.image_height = 480;
  core::Blob b;
  b.x = 12.25;
  b.y = 400.5;
  b.area = 9;
  b.intensity = 0.75f;
  b.colour_class = 3;
  b.view = core::View::RightMirror;
  b.marker_id = 42;
  f.blobs = {b, b};
  Blobs msg;
  conversions::toMsg(f, msg);
  EXPECT_EQ(msg.blobs[0].view, Blob2D::VIEW_RIGHT_MIRROR);
  const core::BlobFrame back = conversions::fromMsg(msg);
  ASSERT_EQ(back.blobs.size(), 2u);
  EXPECT_EQ(back.frame, 7u);
  EXPECT_EQ(back.image_width, 720);
  EXPECT_DOUBLE_EQ(back.blobs[1].x, 12.25);
  EXPECT_EQ(back.blobs[1].view, core::View::RightMirror);
  EXPECT_EQ(back.blobs[1].marker_id, 42);
}

TEST(Conversions, CandidatesAndMarkersRoundTrip) {
  core::CandidateFrame cf;
  core::Candidate c;
  c.position = {0.01, -0.02, 0.55};
  c.colour_class = 1;
  c.mirrors = core::kMirrorLeftBit | core::kMirrorRightBit;
  c.frontal_blob = 3;
  c.left_blob = 4;
  c.right_blob = 5;
  c.residual = 1e-4;
  cf.candidates = {c};
  Candidates cm;
  conversions::toMsg(cf, cm);
  EXPECT_EQ(cm.candidates[0].mirrors, Candidate::MIRROR_BOTH);
  const auto cb = conversions::fromMsg(cm);
  EXPECT_LT((cb.candidates[0].position - c.position).norm(), 1e-15);
  EXPECT_EQ(cb.candidates[0].right_blob, 5);

  core::MarkerFrame mf;
  core::MarkerState s;
  s.id = 9;
  s.name = "nose_tip";
  s.status = core::MarkerStatus::Estimated;
  s.position = {0.1, 0.2, 0.3};
  s.views = core::viewBit(core::View::Frontal) | core::viewBit(core::View::LeftMirror);
  mf.markers = {s};
  mf.num_estimated = 1;
  MarkerArray mm;
  conversions::toMsg(mf, mm);
  EXPECT_EQ(mm.markers[0].status, Marker::ESTIMATED);
  EXPECT_EQ(mm.markers[0].views, 3);
  const auto mb = conversions::fromMsg(mm);
  EXPECT_EQ(mb.markers[0].name, "nose_tip");
  EXPECT_EQ(mb.num_estimated, 1u);
}

TEST(Conversions, CandidateRaysRoundTrip) {
  core::CandidateFrame cf;
  core::BlobRay r;
  r.origin = {-0.3, 0.01, 0.02};
  r.direction = Eigen::Vector3d(0.6, -0.1, 0.79).normalized();
  r.colour_class = 2;
  r.view = core::View::LeftMirror;
  r.blob = 17;
  cf.rays = {r};
  Candidates cm;
  conversions::toMsg(cf, cm);
  ASSERT_EQ(cm.rays.size(), 1u);
  EXPECT_EQ(cm.rays[0].view, Blob2D::VIEW_LEFT_MIRROR);
  EXPECT_EQ(cm.rays[0].blob, 17);
  const core::CandidateFrame back = conversions::fromMsg(cm);
  ASSERT_EQ(back.rays.size(), 1u);
  EXPECT_EQ(back.rays[0].origin, r.origin);
  EXPECT_EQ(back.rays[0].direction, r.direction);
  EXPECT_EQ(back.rays[0].colour_class, 2);
  EXPECT_EQ(back.rays[0].view, core::View::LeftMirror);
  EXPECT_EQ(back.rays[0].blob, 17);
}

TEST(Conversions, CameraInfoRoundTripAndValidation) {
  const core::CameraModel cam(720, 480, {560, 0, 359.5, 0, 560, 239.5, 0, 0, 1}, {-0.06, 0.02, 0.0005, -0.0003, 0});
  const sensor_msgs::CameraInfo info = conversions::toCameraInfo(cam, "camera_optical_frame");
  const core::CameraModel back = conversions::fromCameraInfo(info);
  EXPECT_EQ(back.K(), cam.K());
  EXPECT_EQ(back.D(), cam.D());
  sensor_msgs::CameraInfo zero = info;
  zero.K.fill(0.0);
  EXPECT_THROW(conversions::fromCameraInfo(zero), std::invalid_argument);
  sensor_msgs::CameraInfo nan = info;
  nan.K[0] = NAN;
  EXPECT_THROW(conversions::fromCameraInfo(nan), std::invalid_argument);
  sensor_msgs::CameraInfo nosize = info;
  nosize.width = 0;
  EXPECT_THROW(conversions::fromCameraInfo(nosize), std::invalid_argument);
  sensor_msgs::CameraInfo fisheye = info;
  fisheye.distortion_model = "equidistant";
  EXPECT_THROW(conversions::fromCameraInfo(fisheye), std::invalid_argument);
}

TEST(Conversions, TransformRoundTrip) {
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  pose.rotate(Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 2, 3).normalized()));
  pose.pretranslate(Eigen::Vector3d(0.01, -0.02, 0.55));
  const Eigen::Isometry3d back = conversions::fromTransformMsg(conversions::toTransformMsg(pose));
  EXPECT_LT((back.matrix() - pose.matrix()).norm(), 1e-12);
}

TEST(Conversions, HeadPoseEstimateToMessage) {
  core::HeadPoseEstimate e;
  e.frame = 42;
  e.status = core::HeadPoseStatus::Measured;
  e.pose = Eigen::Translation3d(0.01, -0.02, 0.55) * Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitY());
  e.has_fit = true;
  e.fit_rms = 0.0004;
  e.num_head_markers = 7;
  e.used_marker_ids = {300, 301, 305};
  e.facial_support = 0.75;
  std_msgs::Header header;
  header.stamp = ros::Time(12.5);
  header.frame_id = "camera_optical_frame";
  HeadPose m = conversions::toHeadPoseMsg(e, header, "head");
  EXPECT_EQ(m.header.stamp, header.stamp);
  EXPECT_EQ(m.header.frame_id, "camera_optical_frame");
  EXPECT_EQ(m.child_frame_id, "head");
  EXPECT_EQ(m.frame, 42u);
  EXPECT_EQ(m.status, HeadPose::TRACKING);
  EXPECT_EQ(m.head_marker_ids, e.used_marker_ids);
  EXPECT_EQ(m.num_head_markers, 7u);
  EXPECT_DOUBLE_EQ(m.residual, 0.0004);
  EXPECT_FALSE(m.fit_rejected);
  EXPECT_EQ(m.rejection, "none");
  EXPECT_DOUBLE_EQ(m.facial_support, 0.75);
  EXPECT_LT((conversions::fromPoseMsg(m.pose).matrix() - e.pose.matrix()).norm(), 1e-12);
  // Predicted after a rejected fit: no head markers used, the reason given.
  e.status = core::HeadPoseStatus::Predicted;
  e.has_fit = false;
  e.fit_rejected = true;
  e.rejection = core::HeadFitRejection::Gate;
  m = conversions::toHeadPoseMsg(e, header, "head");
  EXPECT_EQ(m.status, HeadPose::PREDICTED);
  EXPECT_TRUE(m.head_marker_ids.empty());
  EXPECT_TRUE(std::isnan(m.residual));
  EXPECT_TRUE(m.fit_rejected);
  EXPECT_EQ(m.rejection, core::headFitRejectionName(core::HeadFitRejection::Gate));
  // Lost: a NaN pose, never a stale one.
  e.status = core::HeadPoseStatus::Lost;
  e.pose.matrix().setConstant(std::nan(""));
  m = conversions::toHeadPoseMsg(e, header, "head");
  EXPECT_EQ(m.status, HeadPose::LOST);
  EXPECT_TRUE(std::isnan(m.pose.position.x));
  EXPECT_TRUE(std::isnan(m.pose.orientation.w));
}
