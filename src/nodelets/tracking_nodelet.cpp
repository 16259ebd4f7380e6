// TrackingNodelet: head-frame candidates -> every layout marker every frame (core::MarkerTracker),
// with an rviz view and diagnostics. Optionally re-expressed in the camera frame through tf.
//
// Without a layout file (~initialise: true) the layout comes by core::chooseLayoutSource, the rule
// `process` follows: the clip's own CLIP.layout.yaml beside ~clip (a bag), else the built-in
// simulated face's ~builtin_layout on the built-in rig (~builtin_rig), else one initialised from
// the stream. A file found so is published latched on `layout` and tracked. Initialising, it first
// builds one from the stream's neutral start as init_layout does (core::LayoutInitSequence over `blobs` and camera-frame
// `candidates`; head markers by the colours file's head_colour, ~head_pixels, or automatically), writes it to ~layout_out,
// publishes it latched on `layout` (the head-pose stage waits for it there), and then tracks. Its progress is on /diagnostics.
#include <diagnostic_updater/diagnostic_updater.h>
#include <nodelet/nodelet.h>
#include <pluginlib/class_list_macros.hpp>
#include <ros/ros.h>
#include <tf2_ros/buffer.h>
#include <tf2_ros/transform_listener.h>
#include <visualization_msgs/MarkerArray.h>

#include <array>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <ctime>
#include <deque>
#include <filesystem>
#include <memory>
#include <mutex>
#include <string>

#include "mirror_mocap/Blobs.h"
#include "mirror_mocap/Candidates.h"
#include "mirror_mocap/MarkerArray.h"
#include "mirror_mocap/core/layout_init.h"
#include "mirror_mocap/core/layout_source.h"
#include "mirror_mocap/core/marker_layout.h"
#include "mirror_mocap/core/rig.h"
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

// Where an initialised layout goes when ~layout_out is not given: ROS_HOME (default ~/.ros),
// named by the local time it was made.
std::string defaultLayoutOut() {
  std::string home;
  if (const char* ros_home = std::getenv("ROS_HOME"); ros_home && *ros_home) {
    home = ros_home;
  } else if (const char* user_home = std::getenv("HOME"); user_home && *user_home) {
    home = std::string(user_home) + "/.ros";
  } else {
    home = ".";
  }
  const std::time_t now = std::time(nullptr);
  std::tm local{};
  localtime_r(&now, &local);
  char name[64];
  std::strftime(name, sizeof(name), "layout-%Y%m%d-%H%M%S.yaml", &local);
  return home + "/mirror_mocap/" + name;
}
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
    pnh.param("initialise", initialise_, false);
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
    pnh.param("low_rank_modes", p.low_rank.modes, p.low_rank.modes);
    pnh.param("blob_rays", p.blob_rays, p.blob_rays);
    pnh.param("ray_gate", p.ray_gate, p.ray_gate);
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
    if (initialise_ && (auto_init_ || !layout_file.empty())) {
      return fail("parameter 'initialise' builds the layout from the stream: give neither 'layout_file' nor 'auto_init'");
    }
    try {
      core::validateTrackerParams(p);
      params_ = p;
      if (initialise_) {
        std::string clip, builtin_layout;
        bool builtin_rig = false;
        pnh.param("clip", clip, std::string());
        pnh.param("builtin_rig", builtin_rig, false);
        pnh.param("builtin_layout", builtin_layout, std::string());
        layout_choice_ = core::chooseLayoutSource("", clip, builtin_rig, builtin_layout);
        if (layout_choice_.source == core::LayoutSource::Initialise) {
          if (!setUpInitialisation(pnh)) return;
        } else {
          layout_file = layout_choice_.path;
          tracker_ = std::make_unique<core::MarkerTracker>(core::loadLayout(layout_file), p);
        }
      } else if (auto_init_) {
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
          return fail("parameter 'layout_file' is required (a marker layout YAML) unless auto_init or initialise is true");
        }
        tracker_ = std::make_unique<core::MarkerTracker>(core::loadLayout(layout_file), p);
      }
    } catch (const std::exception& e) {
      if (initialise_ && !layout_file.empty()) {
        return fail(layout_choice_.reason + ": unusable (" + e.what() + "); give layout:= or remove it to initialise one");
      }
      if (initialise_) return fail(std::string("initialisation or tracker parameters unusable: ") + e.what());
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
    // The results: a second of frames may wait for a subscriber in another process (a recorder on
    // a busy machine) before the oldest is dropped.
    constexpr std::uint32_t kResultQueue = 30;
    if (publish_camera_frame_) camera_pub_ = nh.advertise<MarkerArray>("markers_camera", kResultQueue);
    markers_pub_ = nh.advertise<MarkerArray>("markers", kResultQueue);
    visualisation_pub_ = nh.advertise<visualization_msgs::MarkerArray>("markers/visualization", 2);
    if (initialise_ && tracker_) {
      // The layout the rule found goes where an initialised one would: the head-pose and
      // face-animation stages wait for it on `layout`.
      layout_pub_ = nh.advertise<MarkerArray>("layout", 1, true);
      MarkerArray::Ptr msg = boost::make_shared<MarkerArray>();
      conversions::layoutToMsg(tracker_->layout(), *msg);
      msg->header.stamp = ros::Time::now();
      layout_pub_.publish(msg);
      initialised_ = layout_choice_.reason;
    }
    if (sequence_) {
      layout_pub_ = nh.advertise<MarkerArray>("layout", 1, true);
      // Frames of the whole initialisation may queue up while it runs.
      blobs_sub_ = nh.subscribe("blobs", 30, &TrackingNodelet::onBlobs, this);
      camera_candidates_sub_ = nh.subscribe("candidates", 30, &TrackingNodelet::onCameraCandidates, this);
      status_message_ = "initialising the layout: waiting for blobs and candidates";
    } else {
      candidates_sub_ = nh.subscribe("candidates_head", 5, &TrackingNodelet::onCandidates, this);
    }
    // Frames drive the diagnostics; the timer keeps them coming (and going stale) when none do.
    diagnostics_timer_ = nh.createWallTimer(ros::WallDuration(0.5), [this](const ros::WallTimerEvent&) {
      std::lock_guard<std::mutex> lock(mutex_);
      diagnostics_->update();
    });
    if (initialise_) NODELET_INFO("layout: %s", layout_choice_.reason.c_str());
    if (tracker_) {
      NODELET_INFO(
          "tracking %zu markers of '%s' (rectification %s, %s estimation; gate %.1f mm, neighbourhood "
          "%.1f mm)",
          tracker_->layout().markers.size(), layout_file.c_str(), p.rectification ? "on" : "off", estimation.c_str(),
          1e3 * tracker_->params().search_radius, 1e3 * tracker_->params().neighbours.radius);
    } else if (sequence_) {
      NODELET_INFO(
          "no layout: initialising one from the stream's first %zu frames (%d of a neutral face with slow head motion; "
          "head markers %s); it will be written to %s",
          sequence_->framesNeeded(), init_options_.auto_init.frames,
          init_options_.head_source == core::HeadMarkerSource::Colour
              ? ("of colour class " + std::to_string(init_options_.head_colour)).c_str()
          : init_options_.head_source == core::HeadMarkerSource::Pixels ? "at ~head_pixels"
                                                                        : "found automatically",
          layout_out_.c_str());
    } else {
      NODELET_INFO("initialising the marker layout automatically from %d frames of a neutral face", auto_params_.frames);
    }
  }

  // ~initialise: the options of core::LayoutInitSequence from the parameters. False after fail().
  bool setUpInitialisation(ros::NodeHandle& pnh) {
    core::LayoutInitOptions& o = init_options_;
    std::string rig_file, colours_file;
    pnh.param("rig_file", rig_file, std::string());
    pnh.param("colours_file", colours_file, std::string());
    pnh.param("head_frame", init_frame_id_, std::string("head"));
    pnh.param("init_neutral_frames", o.auto_init.frames, o.auto_init.frames);
    pnh.param("init_watch_frames", o.rigidity_frames, o.rigidity_frames);
    pnh.param("init_rigidity_tolerance", o.rigidity_tolerance, o.rigidity_tolerance);
    pnh.param("init_accept_motion", o.accept_motion, o.accept_motion);
    std::vector<double> pixels;
    pnh.param("head_pixels", pixels, pixels);
    if (pixels.size() % 2 != 0) {
      fail("parameter 'head_pixels' must list x, y pairs (frontal-view pixels of the first frame)");
      return false;
    }
    for (std::size_t i = 0; i + 1 < pixels.size(); i += 2) o.head_pixels.emplace_back(pixels[i], pixels[i + 1]);
    core::RigConfig& rig = init_rig_;
    if (!rig_file.empty()) rig = core::loadRig(rig_file);
    if (!o.head_pixels.empty()) {
      if (rig_file.empty()) {
        fail("parameter 'head_pixels' needs 'rig_file' (the camera that maps the markers to pixels)");
        return false;
      }
      o.head_source = core::HeadMarkerSource::Pixels;
    } else if (!colours_file.empty()) {
      core::useHeadColourOf(colours_file, o);
    }
    bool replace = true;
    pnh.param("layout_out_replace", replace, replace);
    if (!layout_out_.empty() && !replace && std::filesystem::exists(layout_out_)) {
      const std::string existing = layout_out_;
      layout_out_ = defaultLayoutOut();
      NODELET_WARN("%s exists (give it as layout:= to use it); the initialised layout goes to %s instead", existing.c_str(),
                   layout_out_.c_str());
    }
    if (layout_out_.empty()) layout_out_ = defaultLayoutOut();
    sequence_ = std::make_unique<core::LayoutInitSequence>(rig, o);
    return true;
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

  // ~initialise: the blobs a candidates message refers to come first (extraction, then
  // triangulation); a few frames of them are kept.
  void onBlobs(const Blobs::ConstPtr& msg) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!sequence_) return;
    recent_blobs_.push_back(msg);
    while (recent_blobs_.size() > 30) recent_blobs_.pop_front();
  }

  void onCameraCandidates(const Candidates::ConstPtr& msg) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!sequence_) return;
    stats_.received();
    Blobs::ConstPtr blobs;
    for (const Blobs::ConstPtr& b : recent_blobs_) {
      if (b->header.stamp == msg->header.stamp && b->frame == msg->frame) blobs = b;
    }
    if (!blobs) {
      NODELET_WARN_THROTTLE(5.0,
                            "candidates: no blobs message of frame %u (stamp %.6f) kept; frame skipped by the initialisation",
                            msg->frame, msg->header.stamp.toSec());
      stats_.skipped("candidates", "no blobs message of the same frame (initialisation)");
      return;
    }
    const core::CandidateFrame candidates = conversions::fromMsg(*msg);
    for (const core::Candidate& c : candidates.candidates) {
      if (!c.position.allFinite()) return skip("a candidate position is not finite");
    }
    const ros::WallTime work_start = ros::WallTime::now();
    const core::LayoutInitSequence::Step step = sequence_->addFrame(conversions::fromMsg(*blobs), candidates);
    if (step == core::LayoutInitSequence::Step::Collecting) {
      status_message_ = "initialising the layout: " + sequence_->progress();
      if (sequence_->frames() % 30 == 0) NODELET_INFO("%s", status_message_.c_str());
      return diagnostics_->update();
    }
    NODELET_INFO("layout initialisation attempt %zu over %zu frames took %.2f s", sequence_->attempts(),
                 sequence_->framesNeeded(), (ros::WallTime::now() - work_start).toSec());
    if (step == core::LayoutInitSequence::Step::Failed) {
      NODELET_ERROR("no layout from the stream's start (attempt %zu): %s; trying again with the next %zu frames",
                    sequence_->attempts(), sequence_->error().c_str(), sequence_->framesNeeded());
      status_level_ = diagnostic_msgs::DiagnosticStatus::WARN;
      status_message_ = "layout initialisation failed (attempt " + std::to_string(sequence_->attempts()) +
                        "), trying again: " + sequence_->error();
      return diagnostics_->force_update();
    }
    startTracking();
  }

  // ~initialise, done: the layout written, published for the head-pose stage, and tracked.
  void startTracking() {
    core::MarkerLayout layout = sequence_->layout();
    layout.frame_id = init_frame_id_;
    const core::LayoutInitReport& report = sequence_->report();
    std::string written = " and written to " + layout_out_;
    try {
      const std::filesystem::path parent = std::filesystem::path(layout_out_).parent_path();
      if (!parent.empty()) std::filesystem::create_directories(parent);
      core::saveLayout(layout, layout_out_);
    } catch (const std::exception& e) {
      // Tracking goes on with the layout in memory; only the file for the next run is missing.
      NODELET_ERROR("the initialised layout could not be written to ~layout_out '%s': %s", layout_out_.c_str(), e.what());
      written = " (not written: " + std::string(e.what()) + ")";
    }
    try {
      tracker_ = std::make_unique<core::MarkerTracker>(layout, params_);
    } catch (const std::exception& e) {
      NODELET_ERROR("the initialised layout is unusable (%s); initialising again", e.what());
      sequence_ = std::make_unique<core::LayoutInitSequence>(init_rig_, init_options_);
      status_level_ = diagnostic_msgs::DiagnosticStatus::WARN;
      status_message_ = std::string("the initialised layout is unusable: ") + e.what();
      return;
    }
    NODELET_INFO(
        "layout initialised from %zu frames: %zu markers (%zu head markers, rigid within %.3f mm), %zu suspected ghosts%s; "
        "reuse it with layout:=%s",
        report.frames, report.markers, report.head_markers, 1e3 * report.head_rigidity, report.suspected_ghosts, written.c_str(),
        layout_out_.c_str());
    for (const std::string& w : report.warnings) NODELET_WARN("layout initialisation: %s", w.c_str());
    MarkerArray::Ptr msg = boost::make_shared<MarkerArray>();
    conversions::layoutToMsg(layout, *msg);
    msg->header.stamp = ros::Time(sequence_->firstStamp());
    layout_pub_.publish(msg);
    initialised_ = "layout initialised from the stream" + written;
    sequence_.reset();
    recent_blobs_.clear();
    blobs_sub_.shutdown();
    camera_candidates_sub_.shutdown();
    candidates_sub_ = getNodeHandle().subscribe("candidates_head", 5, &TrackingNodelet::onCandidates, this);
    status_level_ = diagnostic_msgs::DiagnosticStatus::OK;
    status_message_ = "layout initialised; waiting for candidates_head";
    diagnostics_->force_update();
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
    if (sequence_) {
      stat.add("initialisation", sequence_->progress());
      stat.add("initialisation attempts", sequence_->attempts());
      if (!sequence_->error().empty()) stat.add("initialisation: last error", sequence_->error());
    }
    if (!initialised_.empty()) stat.add("initialisation", initialised_);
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
  // ~initialise: the layout from the stream's start, and the frames' blobs it needs
  bool initialise_ = false;
  core::LayoutInitOptions init_options_;
  core::RigConfig init_rig_;  // the camera, for ~head_pixels
  std::unique_ptr<core::LayoutInitSequence> sequence_;
  std::deque<Blobs::ConstPtr> recent_blobs_;
  std::string init_frame_id_ = "head", initialised_;
  core::LayoutChoice layout_choice_;  // ~initialise: where the layout comes from
  ros::Subscriber blobs_sub_, camera_candidates_sub_;
  ros::Publisher layout_pub_;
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
