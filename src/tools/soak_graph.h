// The soak / graph benchmark engine shared by the `soak` tool (src/tools/soak.cpp) and the soak
// rostest (test/ros/soak.cpp): the nodelets of launch/track.launch (extraction, triangulation,
// head pose, tracking) loaded in this process with nodelet::Loader, so messages pass between them
// intra-process as shared pointers (zero copy), fed with simulated camera frames:
//   - paced (rate_hz > 0): one frame every 1/rate seconds, like a camera that never waits;
//   - unpaced (rate_hz = 0): as fast as the graph takes them, at most `in_flight` frames
//     published ahead of the last MarkerArray (fewer than any subscriber queue, so a frame lost is
//     a real loss, not a full queue).
// It reports frames in vs MarkerArrays out, the backlog between stages, resident memory
// (/proc/self/status VmRSS) and the latency image stamp -> MarkerArray, and to each stage's output
// on the way.
#pragma once

#include <nodelet/loader.h>
#include <ros/ros.h>
#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/Image.h>
#include <sensor_msgs/image_encodings.h>

#include <boost/thread/condition_variable.hpp>
#include <boost/thread/mutex.hpp>

#include <unistd.h>

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <map>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "mirror_mocap/Blobs.h"
#include "mirror_mocap/Candidates.h"
#include "mirror_mocap/MarkerArray.h"
#include "mirror_mocap/core/marker_layout.h"
#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/ros/conversions.h"
#include "mirror_mocap/sim/simulator.h"

namespace mirror_mocap {
namespace soak {

struct SoakOptions {
  std::uint64_t frames = 3000;
  double rate_hz = 30.0;  // 0: unpaced, as fast as the graph takes frames
  int in_flight = 2;      // unpaced: frames published ahead of the last MarkerArray
  int clip_frames = 120;  // distinct rendered frames, played forwards then backwards (no jump)
  int num_markers = 300;  // facial markers of the simulated face (plus 7 head markers)
  std::string rig_file;   // the rig (720x480 by default)
  std::string colours_file;
  std::string ns = "/soak";       // namespace of the graph's topics
  double drop_timeout_s = 2.0;    // unpaced: a frame without a MarkerArray after this long is dropped
  double progress_every_s = 0.0;  // > 0: a progress line on stderr this often
  int worker_threads = 4;         // the nodelet manager's, as in track.launch
};

// Latencies in 10 us bins up to 1 s (a fixed, pre-touched table: recording does not grow the
// memory being measured).
struct LatencyHistogram {
  static constexpr std::size_t kBins = 100000;
  static constexpr double kBinMs = 0.01;
  std::vector<std::uint32_t> bins;
  double max_ms = 0.0;
  std::uint64_t samples = 0;

  void prepare() {
    bins.assign(kBins, 1);  // touch every page now, then clear
    std::fill(bins.begin(), bins.end(), 0u);
    max_ms = 0.0;
    samples = 0;
  }
  void add(double ms) {
    ++bins[std::min(kBins - 1, static_cast<std::size_t>(std::max(0.0, ms) / kBinMs))];
    max_ms = std::max(max_ms, ms);
    ++samples;
  }
  // q in [0, 1] of the latencies (nearest rank, to the 10 us bin's upper edge).
  double quantile(double q) const {
    if (samples == 0) return 0.0;
    const std::uint64_t rank = std::min<std::uint64_t>(samples, static_cast<std::uint64_t>(q * samples) + 1);
    std::uint64_t seen = 0;
    for (std::size_t b = 0; b < bins.size(); ++b) {
      seen += bins[b];
      if (seen >= rank) return std::min(max_ms, (b + 1) * kBinMs);
    }
    return max_ms;
  }
};

struct SoakReport {
  std::uint64_t frames_in = 0, blobs_out = 0, candidates_out = 0, head_out = 0, markers_out = 0;
  std::uint64_t dropped = 0;        // frames_in - markers_out after the graph drained
  std::uint64_t frames_copied = 0;  // input frames that could not reuse their message
  long rss_start_kb = 0;            // graph loaded, clip rendered, before the first frame
  long rss_warm_kb = 0;             // after 10 % of the frames
  long rss_end_kb = 0;              // after the last MarkerArray
  long rss_max_kb = 0;
  // Backlog (messages published upstream and not yet out downstream), maximum seen:
  std::uint64_t max_in_flight = 0;  // images -> MarkerArrays
  std::uint64_t max_extraction_backlog = 0, max_triangulation_backlog = 0, max_head_pose_backlog = 0, max_tracking_backlog = 0;
  std::uint64_t in_flight_end = 0;
  double seconds = 0.0;  // first frame published -> last MarkerArray
  // Latency of each stage's output (its receipt here - the publication of its image): Blobs,
  // Candidates, candidates_head and the MarkerArray, the last one being the graph's latency. On
  // one core the receipt of a stage's output may wait for the next stage's work (every thread
  // shares the core), so the stages' shares are upper bounds there.
  LatencyHistogram blobs_latency, candidates_latency, head_latency, latency;
  double tracked_fraction = 0.0, estimated_fraction = 0.0, lost_fraction = 0.0;  // over all MarkerArrays

  double framesPerSecond() const { return seconds > 0.0 ? markers_out / seconds : 0.0; }
  double latencyQuantile(double q) const { return latency.quantile(q); }
  double latencyMax() const { return latency.max_ms; }
};

// Resident memory of this process in kB (VmRSS of /proc/self/status).
inline long residentKb() {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("VmRSS:", 0) == 0) return std::stol(line.substr(6));
  }
  return -1;
}

class SoakGraph {
 public:
  explicit SoakGraph(const SoakOptions& options) : options_(options) {
    if (options_.frames < 1) throw std::invalid_argument("frames must be >= 1");
    if (!(options_.rate_hz >= 0.0)) throw std::invalid_argument("rate must be >= 0");
    if (options_.in_flight < 1) throw std::invalid_argument("in_flight must be >= 1");
    if (options_.clip_frames < 2) throw std::invalid_argument("clip_frames must be >= 2");
    renderClip();
    loadGraph();
    for (LatencyHistogram* h : {&blobs_latency_, &candidates_latency_, &head_latency_, &latency_}) h->prepare();
    frame_period_ = 1.0 / (options_.rate_hz > 0.0 ? options_.rate_hz : sim_->rig().fps);
    clock_start_ = ros::Time::now();
  }

  SoakReport run() {
    SoakReport report;
    report.rss_start_kb = residentKb();
    report.rss_max_kb = report.rss_start_kb;
    const std::uint64_t warm_frame = std::max<std::uint64_t>(1, options_.frames / 10);
    const ros::WallTime start = ros::WallTime::now();
    ros::WallTime next = start, last_progress = start;
    const ros::WallDuration period(options_.rate_hz > 0.0 ? 1.0 / options_.rate_hz : 0.0);
    for (std::uint64_t k = 0; k < options_.frames; ++k) {
      if (options_.rate_hz > 0.0) {
        next += period;
        const ros::WallDuration wait = next - ros::WallTime::now();
        if (wait > ros::WallDuration(0)) wait.sleep();
      } else {
        waitForWindow();
      }
      publishFrame(k, report);
      sampleBacklog(report);
      if (k + 1 == warm_frame) report.rss_warm_kb = residentKb();
      if ((k & 63) == 0) report.rss_max_kb = std::max(report.rss_max_kb, residentKb());
      const ros::WallTime now = ros::WallTime::now();
      if (options_.progress_every_s > 0.0 && (now - last_progress).toSec() >= options_.progress_every_s) {
        last_progress = now;
        boost::mutex::scoped_lock lock(mutex_);
        std::fprintf(stderr, "[soak] %llu/%llu frames, %llu MarkerArrays, in flight %llu, RSS %ld kB, %.1f s\n",
                     static_cast<unsigned long long>(k + 1), static_cast<unsigned long long>(options_.frames),
                     static_cast<unsigned long long>(markers_out_), static_cast<unsigned long long>(published_ - markers_out_),
                     residentKb(), (now - start).toSec());
      }
    }
    // Drain: wait until every frame came out or nothing has come out for a while.
    std::uint64_t seen = 0;
    ros::WallTime last_change = ros::WallTime::now();
    while (true) {
      std::uint64_t out;
      {
        boost::mutex::scoped_lock lock(mutex_);
        out = markers_out_;
      }
      if (out >= published_) break;
      if (out != seen) {
        seen = out;
        last_change = ros::WallTime::now();
      }
      if ((ros::WallTime::now() - last_change).toSec() > options_.drop_timeout_s) break;
      ros::WallDuration(0.0005).sleep();
    }
    boost::mutex::scoped_lock lock(mutex_);
    // Before the report's own copies of the histograms (1.6 MB), which are not the graph's memory.
    report.rss_end_kb = residentKb();
    report.rss_max_kb = std::max(report.rss_max_kb, report.rss_end_kb);
    report.seconds = (last_out_time_ - start).toSec();
    report.frames_in = published_;
    report.blobs_out = blobs_out_;
    report.candidates_out = candidates_out_;
    report.head_out = head_out_;
    report.markers_out = markers_out_;
    report.dropped = published_ - std::min(published_, markers_out_);
    report.in_flight_end = report.dropped;
    report.blobs_latency = blobs_latency_;
    report.candidates_latency = candidates_latency_;
    report.head_latency = head_latency_;
    report.latency = latency_;
    report.max_in_flight = std::max(report.max_in_flight, max_in_flight_);
    if (report.rss_warm_kb == 0) report.rss_warm_kb = report.rss_start_kb;
    const double markers = static_cast<double>(std::max<std::uint64_t>(1, marker_samples_));
    report.tracked_fraction = tracked_ / markers;
    report.estimated_fraction = estimated_ / markers;
    report.lost_fraction = lost_ / markers;
    return report;
  }

  const sim::Simulator& simulator() const { return *sim_; }

 private:
  void renderClip() {
    const core::RigConfig rig = core::loadRig(options_.rig_file);
    sim::SimOptions sim_options;
    sim_options.num_markers = options_.num_markers;
    sim_ = std::make_unique<sim::Simulator>(rig, sim_options);
    info_ = conversions::toCameraInfo(rig.camera, rig.camera_frame);
    for (int k = 0; k < options_.clip_frames; ++k) {
      cv::Mat bgr;
      sim_->render(sim_->truth(static_cast<std::uint32_t>(k)), bgr);
      auto image = boost::make_shared<sensor_msgs::Image>();
      image->header.frame_id = rig.camera_frame;
      image->width = static_cast<std::uint32_t>(bgr.cols);
      image->height = static_cast<std::uint32_t>(bgr.rows);
      image->encoding = sensor_msgs::image_encodings::BGR8;
      image->step = static_cast<std::uint32_t>(bgr.cols * 3);
      image->data.resize(static_cast<std::size_t>(image->step) * image->height);
      for (int y = 0; y < bgr.rows; ++y)
        std::copy(bgr.ptr<std::uint8_t>(y), bgr.ptr<std::uint8_t>(y) + image->step,
                  image->data.begin() + static_cast<long>(y) * image->step);
      clip_.push_back(image);
    }
    // The layout the head pose and tracking nodelets read: the simulator's own.
    layout_file_ = "/tmp/mirror_mocap_soak_layout_" + std::to_string(getpid()) + ".yaml";
    core::saveLayout(sim_->layout(), layout_file_);
  }

  void loadGraph() {
    const std::string& ns = options_.ns;
    ros::param::set("~num_worker_threads", options_.worker_threads);
    loader_ = std::make_unique<nodelet::Loader>(false);
    ros::param::set(ns + "/extraction/rig_file", options_.rig_file);
    ros::param::set(ns + "/extraction/colours_file", options_.colours_file);
    ros::param::set(ns + "/triangulation/rig_file", options_.rig_file);
    ros::param::set(ns + "/head_pose/layout_file", layout_file_);
    ros::param::set(ns + "/tracking/layout_file", layout_file_);
    for (const auto& [name, type] :
         std::vector<std::pair<std::string, std::string>>{{"extraction", "mirror_mocap/ExtractionNodelet"},
                                                          {"triangulation", "mirror_mocap/TriangulationNodelet"},
                                                          {"head_pose", "mirror_mocap/HeadPoseNodelet"},
                                                          {"tracking", "mirror_mocap/TrackingNodelet"}}) {
      if (!loader_->load(ns + "/" + name, type, nodelet::M_string(), nodelet::V_string()))
        throw std::runtime_error("cannot load " + type);
    }
    image_pub_ = nh_.advertise<sensor_msgs::Image>(ns + "/camera/image_raw", 5);
    info_pub_ = nh_.advertise<sensor_msgs::CameraInfo>(ns + "/camera/camera_info", 5);
    blobs_sub_ = nh_.subscribe<Blobs>(ns + "/blobs", 100, [this](const Blobs::ConstPtr& m) {
      const ros::WallTime now = ros::WallTime::now();
      boost::mutex::scoped_lock lock(mutex_);
      ++blobs_out_;
      recordLatency(m->header.stamp, now, &blobs_latency_);
    });
    candidates_sub_ = nh_.subscribe<Candidates>(ns + "/candidates", 100, [this](const Candidates::ConstPtr& m) {
      const ros::WallTime now = ros::WallTime::now();
      boost::mutex::scoped_lock lock(mutex_);
      ++candidates_out_;
      recordLatency(m->header.stamp, now, &candidates_latency_);
    });
    head_sub_ = nh_.subscribe<Candidates>(ns + "/candidates_head", 100, [this](const Candidates::ConstPtr& m) {
      const ros::WallTime now = ros::WallTime::now();
      boost::mutex::scoped_lock lock(mutex_);
      ++head_out_;
      recordLatency(m->header.stamp, now, &head_latency_);
    });
    markers_sub_ = nh_.subscribe<MarkerArray>(ns + "/markers", 100, [this](const MarkerArray::ConstPtr& m) {
      const ros::WallTime now = ros::WallTime::now();
      boost::mutex::scoped_lock lock(mutex_);
      ++markers_out_;
      last_out_time_ = now;
      const auto sent = recordLatency(m->header.stamp, now, &latency_);
      if (sent != published_at_.end()) published_at_.erase(published_at_.begin(), std::next(sent));  // and older (dropped) ones
      tracked_ += m->num_tracked;
      estimated_ += m->num_estimated;
      lost_ += m->num_lost;
      marker_samples_ += m->markers.size();
      out_changed_.notify_all();
    });
    // Every stage connected before the first frame (all subscribers of one topic in this process
    // count as one).
    const ros::WallTime end = ros::WallTime::now() + ros::WallDuration(20.0);
    while (ros::WallTime::now() < end &&
           (image_pub_.getNumSubscribers() == 0 || info_pub_.getNumSubscribers() == 0 || markers_sub_.getNumPublishers() == 0 ||
            blobs_sub_.getNumPublishers() == 0 || candidates_sub_.getNumPublishers() == 0 || head_sub_.getNumPublishers() == 0)) {
      ros::WallDuration(0.01).sleep();
    }
    if (image_pub_.getNumSubscribers() == 0 || markers_sub_.getNumPublishers() == 0)
      throw std::runtime_error("the nodelet graph did not connect");
  }

  // Unpaced: blocks while `in_flight` frames are out; a frame without output for drop_timeout_s
  // no longer holds the window (it is counted as dropped at the end).
  // Waits on a condition variable, not spinning: on one core a spinning feeder would take the
  // graph's time.
  void waitForWindow() {
    boost::mutex::scoped_lock lock(mutex_);
    ros::WallTime since = ros::WallTime::now();
    std::uint64_t last_out = markers_out_;
    while (published_ >= markers_out_ + released_ + static_cast<std::uint64_t>(options_.in_flight)) {
      out_changed_.timed_wait(lock, boost::posix_time::milliseconds(50));
      if (markers_out_ != last_out) {
        last_out = markers_out_;
        since = ros::WallTime::now();
      } else if ((ros::WallTime::now() - since).toSec() > options_.drop_timeout_s) {
        ++released_;
        return;
      }
    }
  }

  void publishFrame(std::uint64_t k, SoakReport& report) {
    // Forwards then backwards through the clip: the motion stays continuous.
    const std::uint64_t n = clip_.size(), cycle = 2 * n - 2;
    const std::uint64_t phase = k % cycle;
    const std::size_t index = static_cast<std::size_t>(phase < n ? phase : cycle - phase);
    boost::shared_ptr<sensor_msgs::Image>& pooled = clip_[index];
    boost::shared_ptr<sensor_msgs::Image> image = pooled;
    if (image.use_count() > 2) {
      // Still held by a subscriber (besides the pool and `image`): never modify a published
      // message, send a copy.
      image = boost::make_shared<sensor_msgs::Image>(*pooled);
      ++report.frames_copied;
    }
    // The camera's clock: one frame period per frame (the pace, or the rig's rate unpaced), so
    // that the filters see the clip's motion at its rate however fast frames are fed.
    const ros::Time stamp = clock_start_ + ros::Duration(static_cast<double>(k) * frame_period_);
    image->header.stamp = stamp;
    image->header.seq = static_cast<std::uint32_t>(k);
    auto info = boost::make_shared<sensor_msgs::CameraInfo>(info_);
    info->header.stamp = stamp;
    {
      boost::mutex::scoped_lock lock(mutex_);
      published_at_[stamp] = ros::WallTime::now();
      ++published_;
      max_in_flight_ = std::max(max_in_flight_, published_ - std::min(published_, markers_out_));
    }
    info_pub_.publish(info);
    image_pub_.publish(boost::shared_ptr<const sensor_msgs::Image>(image));
  }

  // A stage's output received at `now`: its latency, if its frame is still in flight (an output
  // that comes after the frame's MarkerArray, or of a dropped frame, is not counted). Returns the
  // frame's entry (end() when none). Under mutex_.
  std::map<ros::Time, ros::WallTime>::iterator recordLatency(const ros::Time& stamp, const ros::WallTime& now,
                                                             LatencyHistogram* histogram) {
    const auto sent = published_at_.find(stamp);
    if (sent != published_at_.end()) histogram->add((now - sent->second).toSec() * 1e3);
    return sent;
  }

  void sampleBacklog(SoakReport& report) {
    boost::mutex::scoped_lock lock(mutex_);
    auto gap = [](std::uint64_t in, std::uint64_t out) { return in - std::min(in, out); };
    report.max_extraction_backlog = std::max(report.max_extraction_backlog, gap(published_, blobs_out_));
    report.max_triangulation_backlog = std::max(report.max_triangulation_backlog, gap(blobs_out_, candidates_out_));
    report.max_head_pose_backlog = std::max(report.max_head_pose_backlog, gap(candidates_out_, head_out_));
    report.max_tracking_backlog = std::max(report.max_tracking_backlog, gap(head_out_, markers_out_));
  }

  SoakOptions options_;
  ros::NodeHandle nh_;
  std::unique_ptr<sim::Simulator> sim_;
  std::vector<boost::shared_ptr<sensor_msgs::Image>> clip_;
  sensor_msgs::CameraInfo info_;
  std::string layout_file_;
  std::unique_ptr<nodelet::Loader> loader_;
  ros::Publisher image_pub_, info_pub_;
  ros::Subscriber blobs_sub_, candidates_sub_, head_sub_, markers_sub_;

  boost::mutex mutex_;
  boost::condition_variable out_changed_;  // a MarkerArray arrived
  std::uint64_t published_ = 0, released_ = 0, blobs_out_ = 0, candidates_out_ = 0, head_out_ = 0, markers_out_ = 0;
  std::uint64_t max_in_flight_ = 0;
  std::map<ros::Time, ros::WallTime> published_at_;  // frames in flight: image stamp -> when published
  LatencyHistogram blobs_latency_, candidates_latency_, head_latency_, latency_;
  ros::Time clock_start_;
  double frame_period_ = 1.0 / 30.0;
  double tracked_ = 0.0, estimated_ = 0.0, lost_ = 0.0;
  std::uint64_t marker_samples_ = 0;
  ros::WallTime last_out_time_;
};

}  // namespace soak
}  // namespace mirror_mocap
