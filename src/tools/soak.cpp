// soak: simulated camera frames through the nodelet graph of launch/track.launch (extraction,
// triangulation, head pose, tracking) loaded in this one process with nodelet::Loader
// (intra-process, zero copy), paced like a camera or as fast as the graph takes them. Prints
// frames in vs MarkerArrays out, the backlog between stages, resident memory at start and end,
// throughput and the latency image stamp -> MarkerArray (and to each stage's output on the way).
// Needs a ROS master (roscore).
//
//   rosrun mirror_mocap soak [--frames N (3000)] [--rate HZ (30) | --unpaced] [--in-flight K (2)]
//                            [--cpu C] [--workers W (4)] [--markers N (300)] [--clip-frames F (120)]
//                            [--rig FILE] [--colours FILE] [--progress SECONDS]
//   --cpu C pins the whole process (the feeder and every nodelet thread) to CPU C: "one core".
//   --workers W: the nodelet manager's worker threads (track.launch's num_worker_threads).
#include <ros/ros.h>

#include <sched.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <string>

#include "mirror_mocap/ros/package_paths.h"
#include "command_line.h"
#include "soak_graph.h"

namespace {

const char* kHead =
    "usage: soak [options]\n"
    "\n"
    "Simulated camera frames through the nodelet graph of launch/track.launch (extraction, triangulation,\n"
    "head pose, tracking), loaded in this one process; prints frames in vs MarkerArrays out, the backlog\n"
    "between stages, resident memory, throughput and latencies. Needs a ROS master (roscore).\n";

const char* kTail = "exit codes: 0 no frame dropped, 3 frames dropped, 1 runtime failure (no master, ...), 2 bad options.\n";

std::string fixed1(double v) {
  char buffer[32];
  std::snprintf(buffer, sizeof buffer, "%.1f", v);
  return buffer;
}

}  // namespace

int main(int argc, char** argv) {
  using namespace mirror_mocap;
  namespace po = boost::program_options;
  soak::SoakOptions options;
  options.rig_file = defaultConfigFile("rig.yaml");
  options.colours_file = defaultConfigFile("colours.yaml");
  int cpu = -1;
  ros::init(argc, argv, "soak", ros::init_options::AnonymousName);  // strips ROS remapping arguments
  long long frames = static_cast<long long>(options.frames);
  bool unpaced = false;
  po::options_description cli = tools::optionGroup("options");
  cli.add_options()("frames", tools::atLeast(&frames, 1LL)->default_value(frames)->value_name("N"), "camera frames to feed")(
      "rate", tools::withDefault(tools::atLeast(&options.rate_hz, 0.0), options.rate_hz)->value_name("HZ"),
      "camera rate, frames per second (0: unpaced)")("unpaced", po::bool_switch(&unpaced),
                                                     "as fast as the graph takes frames (same as --rate 0)")(
      "in-flight", tools::atLeast(&options.in_flight, 1)->default_value(options.in_flight)->value_name("K"),
      "unpaced: frames published ahead of the last MarkerArray")(
      "cpu", tools::atLeast(&cpu, 0)->value_name("C"),
      "pin the whole process (the feeder and every nodelet thread) to CPU C: \"one core\" (default: not pinned)")(
      "workers", tools::atLeast(&options.worker_threads, 1)->default_value(options.worker_threads)->value_name("W"),
      "the nodelet manager's worker threads (track.launch's num_worker_threads)")(
      "markers", tools::inRange(&options.num_markers, 50, 3000)->default_value(options.num_markers)->value_name("N"),
      "facial markers of the simulated face, 50..3000 (plus 7 head markers)")(
      "clip-frames", tools::atLeast(&options.clip_frames, 1)->default_value(options.clip_frames)->value_name("F"),
      "distinct rendered frames, played forwards then backwards")("rig", po::value(&options.rig_file)->value_name("FILE"),
                                                                  "rig file (default: the package's config/rig.yaml)")(
      "colours", po::value(&options.colours_file)->value_name("FILE"), "colour classes (default: config/colours.yaml)")(
      "progress", tools::atLeast(&options.progress_every_s, 0.0)->value_name("SECONDS"),
      "a progress line on stderr this often, seconds (default: none)");
  tools::addHelpOption(cli);
  try {
    if (tools::parseCommandLine(tools::arguments(argc, argv), cli).help) {
      std::cout << tools::helpText(kHead, cli, kTail);
      return 0;
    }
  } catch (const tools::UsageError& e) {
    return tools::reportUsageError(std::cerr, "soak", e.what());
  }
  options.frames = static_cast<std::uint64_t>(frames);
  if (unpaced) options.rate_hz = 0.0;
  if (cpu >= 0) {
    // Before any thread exists, so that every thread (spinner, nodelet workers) inherits it.
    cpu_set_t set;
    CPU_ZERO(&set);
    CPU_SET(cpu, &set);
    if (sched_setaffinity(0, sizeof set, &set) != 0) {
      std::fprintf(stderr, "soak: cannot pin to CPU %d: %s\n", cpu, std::strerror(errno));
      return 2;
    }
  }
  if (!ros::master::check()) {
    std::fprintf(stderr, "soak: no ROS master (start roscore)\n");
    return 1;
  }
  ros::AsyncSpinner spinner(1);
  spinner.start();
  try {
    std::fprintf(stderr, "[soak] rendering %d frames and loading the graph...\n", options.clip_frames);
    soak::SoakGraph graph(options);
    const soak::SoakReport r = graph.run();
    std::printf("soak: %llu frames, %s, %d+7 markers, %dx%d, %s\n", static_cast<unsigned long long>(options.frames),
                options.rate_hz > 0.0 ? (fixed1(options.rate_hz) + " fps paced").c_str()
                                      : ("unpaced, " + std::to_string(options.in_flight) + " in flight").c_str(),
                options.num_markers, graph.simulator().rig().camera.width(), graph.simulator().rig().camera.height(),
                cpu >= 0 ? ("pinned to CPU " + std::to_string(cpu)).c_str() : "all CPUs");
    std::printf(
        "  frames in %llu, Blobs %llu, Candidates %llu, candidates_head %llu, MarkerArrays out %llu, dropped %llu"
        " (input messages copied: %llu)\n",
        static_cast<unsigned long long>(r.frames_in), static_cast<unsigned long long>(r.blobs_out),
        static_cast<unsigned long long>(r.candidates_out), static_cast<unsigned long long>(r.head_out),
        static_cast<unsigned long long>(r.markers_out), static_cast<unsigned long long>(r.dropped),
        static_cast<unsigned long long>(r.frames_copied));
    std::printf(
        "  backlog (max): images->MarkerArrays %llu; extraction %llu, triangulation %llu, head pose %llu, "
        "tracking %llu; at the end %llu\n",
        static_cast<unsigned long long>(r.max_in_flight), static_cast<unsigned long long>(r.max_extraction_backlog),
        static_cast<unsigned long long>(r.max_triangulation_backlog), static_cast<unsigned long long>(r.max_head_pose_backlog),
        static_cast<unsigned long long>(r.max_tracking_backlog), static_cast<unsigned long long>(r.in_flight_end));
    std::printf(
        "  resident memory (VmRSS): start %.1f MB, after 10%% %.1f MB, end %.1f MB (end - start %+.1f MB, "
        "end - 10%% %+.1f MB), max %.1f MB\n",
        r.rss_start_kb / 1024.0, r.rss_warm_kb / 1024.0, r.rss_end_kb / 1024.0, (r.rss_end_kb - r.rss_start_kb) / 1024.0,
        (r.rss_end_kb - r.rss_warm_kb) / 1024.0, r.rss_max_kb / 1024.0);
    std::printf("  throughput %.1f frames/s over %.2f s\n", r.framesPerSecond(), r.seconds);
    std::printf("  latency image published -> its MarkerArray received: median %.3f ms, p95 %.3f ms, p99 %.3f ms, max %.3f ms\n",
                r.latencyQuantile(0.5), r.latencyQuantile(0.95), r.latencyQuantile(0.99), r.latencyMax());
    std::printf(
        "  latency to each stage's output, median / p99: Blobs %.3f / %.3f ms, Candidates %.3f / %.3f ms, "
        "candidates_head %.3f / %.3f ms, MarkerArray %.3f / %.3f ms\n",
        r.blobs_latency.quantile(0.5), r.blobs_latency.quantile(0.99), r.candidates_latency.quantile(0.5),
        r.candidates_latency.quantile(0.99), r.head_latency.quantile(0.5), r.head_latency.quantile(0.99), r.latency.quantile(0.5),
        r.latency.quantile(0.99));
    std::printf("  markers per MarkerArray: tracked %.1f %%, estimated %.1f %%, lost %.1f %%\n", 100.0 * r.tracked_fraction,
                100.0 * r.estimated_fraction, 100.0 * r.lost_fraction);
    spinner.stop();
    return r.dropped == 0 ? 0 : 3;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "soak: %s\n", e.what());
    return 1;
  }
}
