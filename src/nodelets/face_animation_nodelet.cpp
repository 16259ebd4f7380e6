// FaceAnimationNodelet: tracked markers (head frame) -> ARKit-named blendshape weights of the ICT
// face (data/ict_face). The maths is core::BlendshapeSolver, registered once to the layout.
//
// Subscribes  markers       (mirror_mocap/MarkerArray, head frame, from TrackingNodelet)
// Publishes   blendshapes   (mirror_mocap/Blendshapes, stamped and framed like the markers)
//             face_mesh     (visualization_msgs/Marker TRIANGLE_LIST, head frame, a message per
//                            markers message: the face mesh the markers drive by RBF, coloured by
//                            displacement; sim/face_animation.h)
//             blendshape_bars (visualization_msgs/MarkerArray: the weights as bars beside the head,
//                           ros/blendshape_bars.h; built only while someone subscribes)
//             /diagnostics  fit residual, markers used, shapes the layout cannot see, units
// Parameters  ~layout_file (or ~layout_topic: the layout latched on that topic, the tracking stage's
//             initialised one), ~head_frame (default head), ~temporal_weight, ~sparsity,
//             ~estimated_weight (core::BlendshapeSolverOptions);
//             ~face_mesh (default true: publish face_mesh), ~face (OBJ, head frame, metres; empty:
//             the ICT neutral), ~target (OBJ to retarget onto; empty: none), ~target_landmarks
//             ("ict" or a YAML file of point pairs), ~face_distance (geodesic | euclidean),
//             ~face_colour_full_scale (m, displacement shown red, default 0.01); ~bars_origin
//             ([x, y, z] m in the head frame: the top bar's left end; default beside the left cheek).
#include <diagnostic_updater/diagnostic_updater.h>
#include <nodelet/nodelet.h>
#include <pluginlib/class_list_macros.hpp>
#include <ros/ros.h>
#include <visualization_msgs/Marker.h>

#include <cmath>
#include <memory>
#include <mutex>
#include <sstream>
#include <string>
#include <vector>

#include "mirror_mocap/Blendshapes.h"
#include "mirror_mocap/MarkerArray.h"
#include "mirror_mocap/core/blendshape_solver.h"
#include "mirror_mocap/core/marker_layout.h"
#include "mirror_mocap/ros/blendshape_bars.h"
#include "mirror_mocap/ros/conversions.h"
#include "mirror_mocap/ros/face_mesh_marker.h"
#include "mirror_mocap/ros/frame_rejection.h"
#include "mirror_mocap/ros/frame_statistics.h"
#include "mirror_mocap/ros/startup_failure.h"
#include "mirror_mocap/sim/face_animation.h"
#include "mirror_mocap/sim/ict_face.h"

namespace mirror_mocap {

class FaceAnimationNodelet : public nodelet::Nodelet {
 private:
  void onInit() override {
    ros::NodeHandle& pnh = getPrivateNodeHandle();
    std::string layout_file, layout_topic;
    pnh.param<std::string>("layout_file", layout_file, "");
    pnh.param<std::string>("layout_topic", layout_topic, "");
    if (layout_file.empty() && layout_topic.empty()) {
      fail(
          "parameter ~layout_file is required (the marker layout the markers follow) unless ~layout_topic names the "
          "topic the layout comes on");
      return;
    }
    if (layout_file.empty()) {
      // The layout the tracking stage initialised (latched): the rest starts when it comes.
      layout_sub_ = getNodeHandle().subscribe<MarkerArray>(layout_topic, 1, [this](const MarkerArray::ConstPtr& msg) {
        std::lock_guard<std::mutex> lock(mutex_);
        if (solver_) return;
        layout_sub_.shutdown();
        start(conversions::layoutFromMsg(*msg), "the layout on " + layout_sub_.getTopic());
      });
      NODELET_INFO("face animation: waiting for the layout on %s", layout_sub_.getTopic().c_str());
      return;
    }
    core::MarkerLayout layout;
    try {
      layout = core::loadLayout(layout_file);
    } catch (const std::exception& e) {
      fail("parameter ~layout_file '" + layout_file + "' unusable: " + e.what());
      return;
    }
    start(layout, "'" + layout_file + "'");
  }

  // The solver, the face mesh and the topics for the layout from `source`.
  void start(const core::MarkerLayout& layout, const std::string& source) {
    ros::NodeHandle& nh = getNodeHandle();
    ros::NodeHandle& pnh = getPrivateNodeHandle();
    pnh.param<std::string>("head_frame", head_frame_, "head");
    core::BlendshapeSolverOptions options;
    pnh.param("temporal_weight", options.temporal_weight, options.temporal_weight);
    pnh.param("sparsity", options.sparsity, options.sparsity);
    pnh.param("estimated_weight", options.estimated_weight, options.estimated_weight);
    try {
      core::validateLayout(layout, 254, false, source);
      const sim::IctFace ict = sim::loadIctFace();
      solver_ = std::make_unique<core::BlendshapeSolver>(ict.basis(), layout, options);
    } catch (const std::exception& e) {
      fail("the layout " + source + ", the ICT face or the solver parameters unusable (~layout_file): " + e.what());
      return;
    }
    if (!initFaceMesh(layout)) return;
    for (const auto& n : solver_->unobservable()) unobservable_ += (unobservable_.empty() ? "" : " ") + n;
    if (!solver_->unitsNote().empty()) NODELET_WARN("face animation: %s", solver_->unitsNote().c_str());

    updater_ = std::make_unique<diagnostic_updater::Updater>(nh, pnh, getName());
    updater_->setHardwareID(head_frame_);
    updater_->add("face animation", this, &FaceAnimationNodelet::diagnose);
    pub_ = nh.advertise<Blendshapes>("blendshapes", 10);
    setUpBars(nh, pnh);
    sub_ = nh.subscribe("markers", 10, &FaceAnimationNodelet::onMarkers, this);
    diag_timer_ = nh.createWallTimer(ros::WallDuration(1.0), [this](const ros::WallTimerEvent&) {
      std::lock_guard<std::mutex> lock(mutex_);
      updater_->update();
    });
    NODELET_INFO("face animation: %zu ICT shapes on %d of %zu layout markers of %s (registration rms %.2f mm)%s%s",
                 solver_->names().size(), solver_->numAttached(), layout.markers.size(), source.c_str(),
                 1e3 * solver_->registrationRms(), unobservable_.empty() ? "" : "; not seen: ", unobservable_.c_str());
  }

  void fail(const std::string& why) {
    NODELET_FATAL("%s; not subscribing", why.c_str());
    startup_failure_.report(getNodeHandle(), getPrivateNodeHandle(), getName(), "face animation", why);
  }

  void onMarkers(const MarkerArray::ConstPtr& msg) {
    std::lock_guard<std::mutex> lock(mutex_);
    stats_.received();
    const ros::WallTime start = ros::WallTime::now();
    if (!msg->header.frame_id.empty() && msg->header.frame_id != head_frame_) {
      bad_input_ = "frame_id '" + msg->header.frame_id + "' is not ~head_frame '" + head_frame_ + "'";
      const FrameRejection::Verdict verdict =
          rejection_.reject(stats_, sub_.getTopic(), bad_input_, "frame_id is not ~head_frame");
      if (verdict.log) NODELET_ERROR("%s", verdict.message.c_str());
      return;
    }
    bad_input_.clear();
    const core::MarkerFrame frame = conversions::fromMsg(*msg);
    const core::BlendshapeFit& fit = solver_->solve(frame);
    auto out = boost::make_shared<Blendshapes>();
    out->header = msg->header;
    out->names = solver_->names();
    out->weights.assign(fit.weights.begin(), fit.weights.end());
    pub_.publish(out);
    publishFaceMesh(frame, msg->header);
    publishBars(*out);
    last_ok_ = fit.ok;
    last_residual_ = fit.residual_rms;
    last_markers_ = fit.num_markers;
    ++frames_;
    stats_.processed((ros::WallTime::now() - start).toSec());
  }

  // The face mesh the markers drive (~face, ~target): set up once; false (after fail()) when the
  // meshes or correspondences are unusable.
  bool initFaceMesh(const core::MarkerLayout& layout) {
    ros::NodeHandle& pnh = getPrivateNodeHandle();
    bool publish = true;
    pnh.param("face_mesh", publish, publish);
    if (!publish) return true;
    sim::FaceAnimationSetup setup;
    std::string distance = "geodesic";
    pnh.param<std::string>("face", setup.face_mesh, "");
    pnh.param<std::string>("target", setup.target_mesh, "");
    pnh.param<std::string>("target_landmarks", setup.target_landmarks, setup.target_landmarks);
    pnh.param<std::string>("face_distance", distance, distance);
    pnh.param("face_colour_full_scale", face_colour_full_scale_, face_colour_full_scale_);
    try {
      setup.distance = core::rbfDistanceFromName(distance);
      face_animator_ = std::make_unique<sim::FaceAnimator>(setup, layout);
    } catch (const std::exception& e) {
      fail("face mesh (~face '" + setup.face_mesh + "', ~target '" + setup.target_mesh + "', ~target_landmarks '" +
           setup.target_landmarks + "', ~face_distance '" + distance + "') unusable: " + e.what());
      return false;
    }
    face_mesh_pub_ = getNodeHandle().advertise<visualization_msgs::Marker>("face_mesh", 2);
    NODELET_INFO("face animation: face_mesh: %s", face_animator_->description().c_str());
    return true;
  }

  void publishFaceMesh(const core::MarkerFrame& frame, const std_msgs::Header& header) {
    if (!face_animator_) return;
    face_animator_->deform(frame, &face_vertices_);
    if (face_mesh_pub_.getNumSubscribers() == 0) return;  // the deformation keeps its held markers current
    auto marker = boost::make_shared<visualization_msgs::Marker>();
    marker->header = header;
    marker->ns = "face_mesh";
    const core::FaceDeformer& mesh = face_animator_->output();
    conversions::toFaceMeshMarker(face_vertices_, mesh.neutral(), mesh.triangles(), face_colour_full_scale_, *marker);
    face_mesh_pub_.publish(marker);
  }

  // The weights as bars in rviz (ros/blendshape_bars.h).
  void setUpBars(ros::NodeHandle& nh, ros::NodeHandle& pnh) {
    std::vector<double> origin;
    if (pnh.getParam("bars_origin", origin)) {
      if (origin.size() == 3 && std::isfinite(origin[0]) && std::isfinite(origin[1]) && std::isfinite(origin[2])) {
        bar_layout_.origin = Eigen::Vector3d(origin[0], origin[1], origin[2]);
      } else {
        NODELET_WARN("face animation: ~bars_origin must be 3 finite numbers [x, y, z] (m); the default is kept");
      }
    }
    for (int k = 0; k < static_cast<int>(solver_->names().size()); ++k) bar_observable_.push_back(solver_->observable(k));
    bars_pub_ = nh.advertise<visualization_msgs::MarkerArray>("blendshape_bars", 2);
  }

  void publishBars(const Blendshapes& weights) {
    if (bars_pub_.getNumSubscribers() == 0) return;
    bars_pub_.publish(
        visualization::blendshapeBars(weights.header, weights.names, weights.weights, bar_observable_, bar_layout_));
  }

  void diagnose(diagnostic_updater::DiagnosticStatusWrapper& stat) {
    stat.add("frames", frames_);
    stats_.addTo(stat);
    stat.add("layout markers on the face model", solver_->numAttached());
    stat.addf("registration RMS [mm]", "%.3f", 1e3 * solver_->registrationRms());
    stat.add("shapes the layout cannot see (fixed at 0)", unobservable_.empty() ? std::string("none") : unobservable_);
    if (!solver_->unitsNote().empty()) stat.add("units", solver_->unitsNote());
    if (!bad_input_.empty()) {
      stat.summary(diagnostic_msgs::DiagnosticStatus::ERROR, "bad input on " + sub_.getTopic() + ": " + bad_input_);
      return;
    }
    if (frames_ == 0) {
      stat.summary(diagnostic_msgs::DiagnosticStatus::WARN, "no markers received yet");
      return;
    }
    stat.add("markers used", last_markers_);
    stat.addf("fit residual RMS [mm]", "%.3f", 1e3 * last_residual_);
    if (!last_ok_) {
      stat.summary(diagnostic_msgs::DiagnosticStatus::WARN, "no usable markers: weights held");
    } else {
      stat.summary(diagnostic_msgs::DiagnosticStatus::OK, "fitting");
    }
    stats_.addStaleness(stat);  // markers that stop arriving are reported, not a stale "fitting"
  }

  std::mutex mutex_;
  std::string head_frame_;
  std::unique_ptr<core::BlendshapeSolver> solver_;
  std::unique_ptr<diagnostic_updater::Updater> updater_;
  ros::Publisher pub_;
  ros::Subscriber sub_, layout_sub_;
  ros::Publisher bars_pub_;
  visualization::BlendshapeBarLayout bar_layout_;
  std::vector<bool> bar_observable_;
  ros::WallTimer diag_timer_;
  std::string unobservable_, bad_input_;
  bool last_ok_ = false;
  double last_residual_ = 0.0;
  int last_markers_ = 0;
  long frames_ = 0;
  FrameStatistics stats_;
  FrameRejection rejection_;  // skipped frames logged per reason
  StartupFailure startup_failure_;
  std::unique_ptr<sim::FaceAnimator> face_animator_;
  core::MeshVertices face_vertices_;
  ros::Publisher face_mesh_pub_;
  double face_colour_full_scale_ = 0.01;
};

}  // namespace mirror_mocap

PLUGINLIB_EXPORT_CLASS(mirror_mocap::FaceAnimationNodelet, nodelet::Nodelet)
