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
#include "soak_graph.h"

namespace {

void usage(const char* argv0) {
  std::fprintf(stderr,
               "usage: %s [--frames N] [--rate HZ | --unpaced] [--in-flight K] [--cpu C] [--workers W] [--markers N]\n"
               "          [--clip-frames F] [--rig FILE] [--colours FILE] [--progress SECONDS]\n",
               argv0);
}

std::string fixed1(double v) {
  char buffer[32];
  std::snprintf(buffer, sizeof buffer, "%.1f", v);
  return buffer;
}

}  // namespace

int main(int argc, char** argv) {
  using namespace mirror_mocap;
  soak::SoakOptions options;
  options.rig_file = defaultConfigFile("rig.yaml");
  options.colours_file = defaultConfigFile("colours.yaml");
  int cpu = -1;
  ros::init(argc, argv, "soak", ros::init_options::AnonymousName);  // strips ROS remapping arguments
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "soak: %s needs a value\n", a.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    try {
      if (a == "--frames") options.frames = std::stoull(value());
      else if (a == "--rate") options.rate_hz = std::stod(value());
      else if (a == "--unpaced") options.rate_hz = 0.0;
      else if (a == "--in-flight") options.in_flight = std::stoi(value());
      else if (a == "--cpu") cpu = std::stoi(value());
      else if (a == "--workers") options.worker_threads = std::stoi(value());
      else if (a == "--markers") options.num_markers = std::stoi(value());
      else if (a == "--clip-frames") options.clip_frames = std::stoi(value());
      else if (a == "--rig") options.rig_file = value();
      else if (a == "--colours") options.colours_file = value();
      else if (a == "--progress") options.progress_every_s = std::stod(value());
      else if (a == "-h" || a == "--help") {
        usage(argv[0]);
        return 0;
      } else {
        std::fprintf(stderr, "soak: unknown option '%s'\n", a.c_str());
        usage(argv[0]);
        return 2;
      }
    } catch (const std::exception&) {
      std::fprintf(stderr, "soak: bad value for %s\n", a.c_str());
      return 2;
    }
  }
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
    std::printf("  frames in %llu, Blobs %llu, Candidates %llu, candidates_head %llu, MarkerArrays out %llu, dropped %llu"
                " (input messages copied: %llu)\n",
                static_cast<unsigned long long>(r.frames_in), static_cast<unsigned long long>(r.blobs_out),
                static_cast<unsigned long long>(r.candidates_out), static_cast<unsigned long long>(r.head_out),
                static_cast<unsigned long long>(r.markers_out), static_cast<unsigned long long>(r.dropped),
                static_cast<unsigned long long>(r.frames_copied));
    std::printf("  backlog (max): images->MarkerArrays %llu; extraction %llu, triangulation %llu, head pose %llu, "
                "tracking %llu; at the end %llu\n",
                static_cast<unsigned long long>(r.max_in_flight), static_cast<unsigned long long>(r.max_extraction_backlog),
                static_cast<unsigned long long>(r.max_triangulation_backlog),
                static_cast<unsigned long long>(r.max_head_pose_backlog),
                static_cast<unsigned long long>(r.max_tracking_backlog), static_cast<unsigned long long>(r.in_flight_end));
    std::printf("  resident memory (VmRSS): start %.1f MB, after 10%% %.1f MB, end %.1f MB (end - start %+.1f MB, "
                "end - 10%% %+.1f MB), max %.1f MB\n",
                r.rss_start_kb / 1024.0, r.rss_warm_kb / 1024.0, r.rss_end_kb / 1024.0,
                (r.rss_end_kb - r.rss_start_kb) / 1024.0, (r.rss_end_kb - r.rss_warm_kb) / 1024.0, r.rss_max_kb / 1024.0);
    std::printf("  throughput %.1f frames/s over %.2f s\n", r.framesPerSecond(), r.seconds);
    std::printf("  latency image published -> its MarkerArray received: median %.3f ms, p95 %.3f ms, p99 %.3f ms, max %.3f ms\n",
                r.latencyQuantile(0.5), r.latencyQuantile(0.95), r.latencyQuantile(0.99), r.latencyMax());
    std::printf("  latency to each stage's output, median / p99: Blobs %.3f / %.3f ms, Candidates %.3f / %.3f ms, "
                "candidates_head %.3f / %.3f ms, MarkerArray %.3f / %.3f ms\n",
                r.blobs_latency.quantile(0.5), r.blobs_latency.quantile(0.99), r.candidates_latency.quantile(0.5),
                r.candidates_latency.quantile(0.99), r.head_latency.quantile(0.5), r.head_latency.quantile(0.99),
                r.latency.quantile(0.5), r.latency.quantile(0.99));
    std::printf("  markers per MarkerArray: tracked %.1f %%, estimated %.1f %%, lost %.1f %%\n", 100.0 * r.tracked_fraction,
                100.0 * r.estimated_fraction, 100.0 * r.lost_fraction);
    spinner.stop();
    return r.dropped == 0 ? 0 : 3;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "soak: %s\n", e.what());
    return 1;
  }
}
