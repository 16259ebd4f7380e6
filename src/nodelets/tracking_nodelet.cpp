// TrackingNodelet: head-frame candidates -> every layout marker every frame (core::MarkerTracker),
// with an rviz view and diagnostics. Optionally re-expressed in the camera frame through tf.
#include <diagnostic_updater/diagnostic_updater.h>
#include <nodelet/nodelet.h>
#include <pluginlib/class_list_macros.hpp>
#include <ros/ros.h>
#include <tf2_ros/buffer.h>
#include <tf2_ros/transform_listener.h>
#include <visualization_msgs/MarkerArray.h>

#include <array>
#include <cmath>
#include <deque>
#include <memory>
#include <mutex>
#include <string>

#include "mirror_mocap/Candidates.h"
#include "mirror_mocap/MarkerArray.h"
#include "mirror_mocap/core/layout_init.h"
#include "mirror_mocap/core/marker_layout.h"
#include "mirror_mocap/core/tracker.h"
#include "mirror_mocap/ros/conversions.h"
#include "mirror_mocap/ros/frame_rejection.h"
#include "mirror_mocap/ros/frame_statistics.h"
#include "mirror_mocap/ros/startup_failure.h"
#include "mirror_mocap/ros/stamp_order.h"

namespace mirror_mocap {

namespace {
// The colour classes as the fluorescent markers look under UV light (pink, cyan-green, dark blue,
// purple); further classes cycle.
constexpr std::array<std::array<float, 3>, 4> kClassColour = {
    {{1.0f, 0.35f, 0.7f}, {0.2f, 0.95f, 0.75f}, {0.2f, 0.3f, 1.0f}, {0.65f, 0.3f, 0.95f}}};
constexpr int kVisualisationClasses = 16;
}  // namespace

class TrackingNodelet : public nodelet::Nodelet {
 public:
  TrackingNodelet() = default;

 private:
  void onInit() override {
    ros::NodeHandle& nh = getNodeHandle();
    ros::NodeHandle& pnh = getPrivateNodeHandle();
    core::TrackerParams p;
    std::string layout_file, estimation = "idw", head_layout_file;
    pnh.param("layout_file", layout_file, std::string());
    pnh.param("auto_init", auto_init_, false);
    pnh.param("layout_out", layout_out_, std::string());
    pnh.param("head_layout_file", head_layout_file, std::string());
    pnh.param("auto_init_frames", auto_params_.frames, auto_params_.frames);
    pnh.param("auto_init_cluster_radius", auto_params_.cluster_radius, auto_params_.cluster_radius);
    pnh.param("auto_init_min_support", auto_params_.min_support, auto_params_.min_support);
    pnh.param("neighbour_radius", p.neighbours.radius, p.neighbours.radius);
    pnh.param("max_neighbours", p.neighbours.max_neighbours, p.neighbours.max_neighbours);
    pnh.param("jf_neighbours", p.neighbours.jf_neighbours, p.neighbours.jf_neighbours);
    pnh.param("alpha", p.neighbours.alpha, p.neighbours.alpha);
    pnh.param("jf_k", p.neighbours.k, p.neighbours.k);
    pnh.param("kc", p.neighbours.kc, p.neighbours.kc);
    pnh.param("rbf_width", p.neighbours.rbf_width, p.neighbours.rbf_width);
    pnh.param("jf_threshold", p.jf_threshold, p.jf_threshold);
    pnh.param("search_radius", p.search_radius, p.search_radius);
    pnh.param("reference_spacing", p.reference_spacing, p.reference_spacing);
    pnh.param("estimation", estimation, estimation);
    pnh.param("estimate_refinements", p.estimate_refinements, p.estimate_refinements);
    pnh.param("rectification", p.rectification, p.rectification);
    pnh.param("head_marker_tolerance", p.head_marker_tolerance, p.head_marker_tolerance);
    pnh.param("process_noise", p.process_noise, p.process_noise);
    pnh.param("measurement_sigma", p.measurement_sigma, p.measurement_sigma);
    pnh.param("publish_camera_frame", publish_camera_frame_, false);
    pnh.param("camera_frame", camera_frame_, std::string("camera_optical_frame"));
    pnh.param("trail_length", trail_length_, 0);

    if (estimation == "idw") {
      p.estimation = core::EstimationMethod::InverseDistance;
    } else if (estimation == "rbf") {
      p.estimation = core::EstimationMethod::RadialBasis;
    } else {
      return fail("parameter 'estimation' must be 'idw' or 'rbf', got '" + estimation + "'");
    }
    if (trail_length_ < 0 || trail_length_ > 300) return fail("parameter 'trail_length' must be in 0..300 frames");
    try {
      core::validateTrackerParams(p);
      params_ = p;
      if (auto_init_) {
        // The head markers (which define the head frame) come from a layout if one is given.
        if (!head_layout_file.empty()) {
          head_layout_ = core::loadLayout(head_layout_file);
        } else if (!layout_file.empty()) {
          head_layout_ = core::loadLayout(layout_file);
        }
        auto_init_frame_id_ = head_layout_.markers.empty() ? std::string("head") : head_layout_.frame_id;
        initialiser_ = std::make_unique<core::AutoInitSequence>(auto_params_, head_layout_);
      } else {
        if (layout_file.empty()) {
          return fail("parameter 'layout_file' is required (a marker layout YAML) unless auto_init is true");
        }
        tracker_ = std::make_unique<core::MarkerTracker>(core::loadLayout(layout_file), p);
      }
    } catch (const std::exception& e) {
      const std::string file = auto_init_ ? (head_layout_file.empty() ? layout_file : head_layout_file) : layout_file;
      return fail("parameter ~layout_file '" + file + "' or tracker parameters unusable: " + e.what());
    }

    diagnostics_ = std::make_unique<diagnostic_updater::Updater>(nh, pnh, getName());
    diagnostics_->setHardwareID("mirror_mocap tracking");
    diagnostics_->add("tracking", this, &TrackingNodelet::diagnose);

    if (publish_camera_frame_ || trail_length_ > 0) {  // trails are drawn in the camera frame
      tf_buffer_ = std::make_unique<tf2_ros::Buffer>();
      tf_listener_ = std::make_unique<tf2_ros::TransformListener>(*tf_buffer_, nh);
    }
    if (publish_camera_frame_) camera_pub_ = nh.advertise<MarkerArray>("markers_camera", 5);
    markers_pub_ = nh.advertise<MarkerArray>("markers", 5);
    visualisation_pub_ = nh.advertise<visualization_msgs::MarkerArray>("markers/visualization", 2);
    candidates_sub_ = nh.subscribe("candidates_head", 5, &TrackingNodelet::onCandidates, this);
    // Frames drive the diagnostics; the timer keeps them coming (and going stale) when none do.
    diagnostics_timer_ = nh.createWallTimer(ros::WallDuration(0.5), [this](const ros::WallTimerEvent&) {
      std::lock_guard<std::mutex> lock(mutex_);
      diagnostics_->update();
    });
    if (tracker_) {
      NODELET_INFO(
          "tracking %zu markers of '%s' (rectification %s, %s estimation; gate %.1f mm, neighbourhood "
          "%.1f mm)",
          tracker_->layout().markers.size(), layout_file.c_str(), p.rectification ? "on" : "off", estimation.c_str(),
          1e3 * tracker_->params().search_radius, 1e3 * tracker_->params().neighbours.radius);
    } else {
      NODELET_INFO("initialising the marker layout automatically from %d frames of a neutral face", auto_params_.frames);
    }
  }

  // A fatal start-up error: logged, and reported on /diagnostics at ERROR.
  void fail(const std::string& why) {
    NODELET_FATAL("%s; not subscribing", why.c_str());
    startup_failure_.report(getNodeHandle(), getPrivateNodeHandle(), getName(), "tracking", why);
  }

  void onCandidates(const Candidates::ConstPtr& msg) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!tracker_ && !initialiser_) return;
    stats_.received();
    const ros::WallTime work_start = ros::WallTime::now();
    const std::string& head_frame = tracker_ ? tracker_->layout().frame_id : auto_init_frame_id_;
    if (msg->header.frame_id != head_frame) {
      return skip("frame_id '" + msg->header.frame_id + "' is not the layout's head frame '" + head_frame + "'");
    }
    core::CandidateFrame frame = conversions::fromMsg(*msg);
    for (const core::Candidate& c : frame.candidates) {
      if (!c.position.allFinite()) return skip("a candidate position is not finite");
    }
    if (!tracker_) return initialise(frame);
    // A single out-of-order message is dropped; a restart (bag loop) goes on to reset the tracker.
    if (order_.check(msg->header.stamp, ros::Time::now()) == StampOrderGuard::Verdict::Stray) {
      NODELET_WARN_THROTTLE(5.0, "candidates_head: stamp %.6f is not after the previous one; message dropped",
                            msg->header.stamp.toSec());
      stats_.skipped("candidates_head", "out of order (stamp not after the last)");
      return;
    }
    const std::uint64_t resets = tracker_->resets();
    const core::MarkerFrame out = tracker_->process(frame);
    if (tracker_->resets() != resets) NODELET_WARN("candidates_head: time went backwards; tracking reset to the layout");

    MarkerArray::Ptr markers = boost::make_shared<MarkerArray>();
    conversions::toMsg(out, *markers);
    markers->header = msg->header;
    markers_pub_.publish(markers);
    if (tracker_->resets() != resets) trails_.clear();
    const bool visualise = visualisation_pub_.getNumSubscribers() > 0;
    core::MarkerFrame in_camera;
    const bool have_camera =
        (publish_camera_frame_ || (visualise && trail_length_ > 0)) && toCameraFrame(out, msg->header, in_camera);
    if (publish_camera_frame_ && have_camera) {
      MarkerArray::Ptr camera_msg = boost::make_shared<MarkerArray>();
      conversions::toMsg(in_camera, *camera_msg);
      camera_msg->header.stamp = msg->header.stamp;
      camera_msg->header.frame_id = camera_frame_;
      camera_pub_.publish(camera_msg);
    }
    if (visualise) publishVisualisation(out, have_camera ? &in_camera : nullptr, msg->header);

    const bool recovered = status_level_ == diagnostic_msgs::DiagnosticStatus::ERROR;
    status_level_ = diagnostic_msgs::DiagnosticStatus::OK;
    status_message_ = "tracking";
    last_ = out;
    ++frames_;
    stats_.processed((ros::WallTime::now() - work_start).toSec());
    if (recovered) {
      diagnostics_->force_update();
    } else {
      diagnostics_->update();
    }
  }

  void initialise(const core::CandidateFrame& frame) {
    const core::AutoInitSequence::Step step = initialiser_->addFrame(frame);
    if (step == core::AutoInitSequence::Step::Collecting) {
      status_message_ = "initialising: " + std::to_string(initialiser_->frames()) + " of " +
                        std::to_string(initialiser_->framesNeeded()) + " frames";
      return diagnostics_->update();
    }
    if (step == core::AutoInitSequence::Step::Failed) {
      NODELET_ERROR_THROTTLE(5.0, "candidates_head: automatic initialisation failed (%s); retrying",
                             initialiser_->error().c_str());
      status_level_ = diagnostic_msgs::DiagnosticStatus::WARN;
      status_message_ = "automatic initialisation failed: " + initialiser_->error();
      return diagnostics_->update();
    }
    try {
      core::MarkerLayout layout = initialiser_->layout();
      layout.frame_id = auto_init_frame_id_;
      if (!layout_out_.empty()) core::saveLayout(layout, layout_out_);
      tracker_ = std::make_unique<core::MarkerTracker>(layout, params_);
      NODELET_INFO("automatic initialisation: %zu facial and %zu head markers from %zu clusters%s%s",
                   initialiser_->stats().facial_markers, layout.headMarkerIndices().size(), initialiser_->stats().clusters,
                   layout_out_.empty() ? "" : "; layout written to ", layout_out_.c_str());
      status_message_ = "tracking";
      initialiser_.reset();
    } catch (const std::exception& e) {
      NODELET_ERROR_THROTTLE(5.0, "candidates_head: the initialised layout is unusable (%s); retrying", e.what());
      initialiser_ = std::make_unique<core::AutoInitSequence>(auto_params_, head_layout_);
      status_level_ = diagnostic_msgs::DiagnosticStatus::WARN;
      status_message_ = std::string("automatic initialisation failed: ") + e.what();
    }
    diagnostics_->update();
  }

  void skip(const std::string& reason) {
    const FrameRejection::Verdict verdict = rejection_.reject(stats_, "candidates_head", reason);
    if (verdict.log) NODELET_ERROR("%s", verdict.message.c_str());
    // A new error is published at once (update() is rate-limited and the next good frame would
    // set OK before the ERROR was ever seen).
    const bool changed = status_level_ != diagnostic_msgs::DiagnosticStatus::ERROR || status_message_ != rejection_.lastError();
    status_level_ = diagnostic_msgs::DiagnosticStatus::ERROR;
    status_message_ = rejection_.lastError();
    if (changed) {
      diagnostics_->force_update();
    } else {
      diagnostics_->update();
    }
  }

  // The markers in the camera frame through tf (camera <- head at the frame's stamp); false and a
  // throttled error when that transform is not available.
  bool toCameraFrame(const core::MarkerFrame& out, const std_msgs::Header& header, core::MarkerFrame& in_camera) {
    if (!tf_buffer_) return false;
    geometry_msgs::TransformStamped camera_from_head;
    try {
      camera_from_head = tf_buffer_->lookupTransform(camera_frame_, header.frame_id, header.stamp, ros::Duration(0.05));
    } catch (const tf2::TransformException& e) {
      // A missing markers_camera message is an error; a trail that misses a point is not.
      if (publish_camera_frame_) {
        NODELET_ERROR_THROTTLE(5.0, "markers_camera: no transform %s <- %s at the frame's stamp: %s", camera_frame_.c_str(),
                               header.frame_id.c_str(), e.what());
      } else {
        NODELET_DEBUG_THROTTLE(5.0, "trails: no transform %s <- %s at the frame's stamp: %s", camera_frame_.c_str(),
                               header.frame_id.c_str(), e.what());
      }
      return false;
    }
    const Eigen::Isometry3d pose = conversions::fromTransformMsg(camera_from_head.transform);
    in_camera = out;
    for (core::MarkerState& s : in_camera.markers) {
      if (s.position.allFinite()) s.position = pose * s.position;
    }
    return true;
  }

  void publishVisualisation(const core::MarkerFrame& out, const core::MarkerFrame* in_camera, const std_msgs::Header& header) {
    // One sphere list per colour class and status: tracked markers solid, estimated ones smaller
    // and translucent, so that gap filling shows at a glance.
    visualization_msgs::MarkerArray::Ptr vis = boost::make_shared<visualization_msgs::MarkerArray>();
    std::array<visualization_msgs::Marker, 2 * kVisualisationClasses> lists;
    for (int k = 0; k < 2 * kVisualisationClasses; ++k) {
      visualization_msgs::Marker& m = lists[k];
      const bool estimated = k >= kVisualisationClasses;
      const auto& rgb = kClassColour[(k % kVisualisationClasses) % kClassColour.size()];
      m.header = header;
      m.ns = estimated ? "estimated" : "tracked";
      m.id = k % kVisualisationClasses;
      m.type = visualization_msgs::Marker::SPHERE_LIST;
      m.action = visualization_msgs::Marker::ADD;
      m.pose.orientation.w = 1.0;
      const double size = estimated ? 0.002 : 0.0035;
      m.scale.x = m.scale.y = m.scale.z = size;
      m.color.r = rgb[0];
      m.color.g = rgb[1];
      m.color.b = rgb[2];
      m.color.a = estimated ? 0.45f : 1.0f;
    }
    for (const core::MarkerState& s : out.markers) {
      if (s.status == core::MarkerStatus::Lost || !s.position.allFinite()) continue;
      const int k =
          (s.colour_class % kVisualisationClasses) + (s.status == core::MarkerStatus::Estimated ? kVisualisationClasses : 0);
      lists[k].points.push_back(conversions::toPoint(s.position));
    }
    for (visualization_msgs::Marker& m : lists) {
      if (m.points.empty()) m.action = visualization_msgs::Marker::DELETE;
      vis->markers.push_back(m);
    }
    if (trail_length_ > 0 && in_camera != nullptr) {
      // Short trails in the camera frame (head and facial motion, where rviz drew the markers in
      // the last frames): one line list. Lost markers break their trail.
      trails_.resize(in_camera->markers.size());
      visualization_msgs::Marker lines;
      lines.header.stamp = header.stamp;
      lines.header.frame_id = camera_frame_;
      lines.ns = "trails";
      lines.type = visualization_msgs::Marker::LINE_LIST;
      lines.pose.orientation.w = 1.0;
      lines.scale.x = 0.0006;
      lines.color.r = lines.color.g = lines.color.b = 0.85f;
      lines.color.a = 0.7f;
      for (std::size_t i = 0; i < in_camera->markers.size(); ++i) {
        const core::MarkerState& s = in_camera->markers[i];
        std::deque<Eigen::Vector3d>& trail = trails_[i];
        if (s.status == core::MarkerStatus::Lost || !s.position.allFinite()) {
          trail.clear();
          continue;
        }
        trail.push_back(s.position);
        while (static_cast<int>(trail.size()) > trail_length_) trail.pop_front();
        for (std::size_t k = 1; k < trail.size(); ++k) {
          lines.points.push_back(conversions::toPoint(trail[k - 1]));
          lines.points.push_back(conversions::toPoint(trail[k]));
        }
      }
      lines.action = lines.points.empty() ? visualization_msgs::Marker::DELETE : visualization_msgs::Marker::ADD;
      vis->markers.push_back(lines);
    }
    visualisation_pub_.publish(vis);
  }

  void diagnose(diagnostic_updater::DiagnosticStatusWrapper& stat) {
    stat.summary(status_level_, status_message_);
    stat.add("frames", frames_);
    stat.add("skipped frames", rejection_.rejected());
    stats_.addTo(stat);
    stats_.addStaleness(stat);
    order_.addTo(stat, "candidates_head");
    if (!tracker_) return;
    stat.add("markers", tracker_->layout().markers.size());
    stat.add("resets", tracker_->resets());
    stat.add("tracked", last_.num_tracked);
    stat.add("estimated", last_.num_estimated);
    stat.add("lost", last_.num_lost);
    stat.add("false tracking", last_.num_false_tracking);
    stat.add("conflicts", last_.num_conflicts);
    const core::TrackerStats& work = tracker_->lastStats();
    stat.add("re-acquiring (last frame)", work.reacquiring);
    stat.add("re-acquired from neighbours (last frame)", work.propagated);
    stat.add("re-acquired by seeds (last frame)", work.seeded);
  }

  std::mutex mutex_;
  std::unique_ptr<core::MarkerTracker> tracker_;
  std::unique_ptr<core::AutoInitSequence> initialiser_;  // the core's sequencing
  core::TrackerParams params_;
  core::AutoInitParams auto_params_;
  core::MarkerLayout head_layout_;
  bool auto_init_ = false;
  std::string layout_out_, auto_init_frame_id_ = "head";
  std::unique_ptr<diagnostic_updater::Updater> diagnostics_;
  StartupFailure startup_failure_;
  std::unique_ptr<tf2_ros::Buffer> tf_buffer_;
  std::unique_ptr<tf2_ros::TransformListener> tf_listener_;
  ros::Subscriber candidates_sub_;
  ros::Publisher markers_pub_, visualisation_pub_, camera_pub_;
  bool publish_camera_frame_ = false;
  std::string camera_frame_;
  int trail_length_ = 0;
  std::vector<std::deque<Eigen::Vector3d>> trails_;  // camera frame, newest last
  core::MarkerFrame last_;
  std::uint64_t frames_ = 0;
  FrameStatistics stats_;             // input rate, time per frame, skipped frames by reason
  FrameRejection rejection_;          // frames skipped, the last error
  StampOrderGuard order_;             // strays dropped, restarts let through
  ros::WallTimer diagnostics_timer_;  // updates the diagnostics when no frame comes
  unsigned char status_level_ = diagnostic_msgs::DiagnosticStatus::OK;
  std::string status_message_ = "waiting for candidates_head";
};

}  // namespace mirror_mocap

PLUGINLIB_EXPORT_CLASS(mirror_mocap::TrackingNodelet, nodelet::Nodelet)
