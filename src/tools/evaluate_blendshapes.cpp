// evaluate_blendshapes: fitted blendshape weights against the simulator's truth.
//
//   rosrun mirror_mocap evaluate_blendshapes CLIP.bag RESULT.bag [--layout FILE]
//
// A program of its own rather than an option of evaluate: it needs the ICT face model (to tell
// which shapes the layout's markers can see) and compares weights, not markers, so evaluate's
// marker figures and options stay as they are.
#include <rosbag/bag.h>
#include <rosbag/view.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

#include "mirror_mocap/Blendshapes.h"
#include "mirror_mocap/core/blendshape_solver.h"
#include "mirror_mocap/core/marker_layout.h"
#include "mirror_mocap/ros/bag_files.h"
#include "mirror_mocap/sim/ict_face.h"
#include "command_line.h"

using namespace mirror_mocap;
namespace po = boost::program_options;

namespace {

const char* kHead = R"(usage: evaluate_blendshapes CLIP.bag RESULT.bag [options]

Compares the blendshape weights of RESULT.bag (/blendshapes, from process --blendshapes) with the
truth of CLIP.bag (/ground_truth/blendshapes, from simulate --face ict), frame by frame (matched by
stamp), and prints each shape's RMS weight error. The overall RMS is over the shapes that move
marked skin: those the layout's markers see (the blendshape solver's test) apart from the eye-look
shapes (eyeLook*, which turn the eyeball and barely move the lids); the others (eye look, shapes
the layout cannot see, a tongue if the model had one) are reported apart.
)";

const char* kTail = "exit codes: 0 success, 1 runtime failure, 2 bad options, 3 above --max-rms.\n";

struct Series {
  std::vector<std::string> names;
  std::map<std::uint64_t, std::vector<float>> by_stamp;  // stamp (ns) -> weights
};

Series readSeries(const std::string& path, const std::string& topic) {
  rosbag::Bag bag;
  openBagForReading(bag, path, "the bag");
  Series s;
  rosbag::View view(bag, rosbag::TopicQuery(std::vector<std::string>{topic}));
  for (const rosbag::MessageInstance& m : view) {
    const Blendshapes::ConstPtr msg = m.instantiate<Blendshapes>();
    if (!msg) continue;
    if (s.names.empty()) s.names = msg->names;
    if (msg->names != s.names || msg->weights.size() != s.names.size()) {
      throw std::runtime_error(path + ": " + topic + " changes its names or has a wrong number of weights");
    }
    s.by_stamp[msg->header.stamp.toNSec()] = msg->weights;
  }
  if (s.by_stamp.empty()) throw std::runtime_error(path + " has no " + topic + " messages");
  return s;
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::string> positional;
  std::string layout_file;
  double max_rms = -1.0;
  try {
    po::options_description options = tools::optionGroup("options");
    options.add_options()
        ("layout", po::value(&layout_file)->value_name("FILE"),
         "the clip's marker layout (default: CLIP without .bag, plus .layout.yaml)")
        ("max-rms", tools::atLeast(&max_rms, 0.0)->value_name("X"),
         "exit with status 3 when the overall RMS weight error exceeds X");
    tools::addHelpOption(options);
    po::options_description hidden;
    hidden.add_options()("bags", po::value(&positional), "CLIP.bag RESULT.bag");
    po::positional_options_description bags;
    bags.add("bags", 2);
    if (tools::parseCommandLine(tools::arguments(argc, argv), options, bags, hidden).help) {
      std::cout << tools::helpText(kHead, options, kTail);
      return 0;
    }
    if (positional.size() != 2) throw tools::UsageError("needs CLIP.bag and RESULT.bag");
  } catch (const tools::UsageError& e) {
    return tools::reportUsageError(std::cerr, "evaluate_blendshapes", e.what());
  }
  try {
    const std::string& clip = positional[0];
    if (layout_file.empty()) {
      layout_file = (clip.size() > 4 && clip.compare(clip.size() - 4, 4, ".bag") == 0 ? clip.substr(0, clip.size() - 4) : clip) +
                    ".layout.yaml";
    }
    const Series truth = readSeries(clip, "/ground_truth/blendshapes");
    const Series fitted = readSeries(positional[1], "/blendshapes");
    const core::MarkerLayout layout = core::loadLayout(layout_file);
    const sim::IctFace ict = sim::loadIctFace();
    const core::BlendshapeSolver solver(ict.basis(), layout);
    const int K = static_cast<int>(solver.names().size());
    // Columns of truth and fit per model shape.
    auto column = [](const Series& s, const std::string& name) {
      for (size_t k = 0; k < s.names.size(); ++k) {
        if (s.names[k] == name) return static_cast<int>(k);
      }
      return -1;
    };
    std::vector<double> sum2(K, 0.0);
    std::vector<int> in_truth(K), in_fit(K);
    for (int k = 0; k < K; ++k) {
      in_truth[k] = column(truth, solver.names()[k]);
      in_fit[k] = column(fitted, solver.names()[k]);
    }
    long frames = 0;
    for (const auto& [stamp, w_fit] : fitted.by_stamp) {
      const auto t = truth.by_stamp.find(stamp);
      if (t == truth.by_stamp.end()) continue;
      ++frames;
      for (int k = 0; k < K; ++k) {
        const double a = in_truth[k] >= 0 ? t->second[in_truth[k]] : 0.0;
        const double b = in_fit[k] >= 0 ? w_fit[in_fit[k]] : 0.0;
        sum2[k] += (a - b) * (a - b);
      }
    }
    if (frames == 0) throw std::runtime_error("no frame of the result matches a frame of the clip by stamp");
    double marked2 = 0.0, rest2 = 0.0;
    int marked = 0, rest = 0;
    std::printf("evaluate_blendshapes: %ld frames, %d shapes\n", frames, K);
    std::printf("%-18s %8s  %s\n", "shape", "RMS", "group");
    for (int k = 0; k < K; ++k) {
      const double rms = std::sqrt(sum2[k] / frames);
      const bool eye_look = solver.names()[k].rfind("eyeLook", 0) == 0;
      const bool counts = solver.observable(k) && !eye_look;
      std::printf("%-18s %8.4f  %s\n", solver.names()[k].c_str(), rms,
                  counts ? "marked skin" : (eye_look ? "eye look" : "not seen by the layout"));
      if (counts) {
        marked2 += sum2[k] / frames;
        ++marked;
      } else {
        rest2 += sum2[k] / frames;
        ++rest;
      }
    }
    const double overall = marked ? std::sqrt(marked2 / marked) : 0.0;
    std::printf("evaluate_blendshapes: weight RMS %.4f over %d shapes that move marked skin; %.4f over the other %d\n",
                overall, marked, rest ? std::sqrt(rest2 / rest) : 0.0, rest);
    if (max_rms >= 0.0 && overall > max_rms) {
      std::printf("evaluate_blendshapes: above --max-rms %.4f\n", max_rms);
      return 3;
    }
  } catch (const std::exception& e) {
    std::cerr << "evaluate_blendshapes: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
