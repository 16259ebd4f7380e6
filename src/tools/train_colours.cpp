// train_colours: learns the marker colour classes (colours.yaml) from footage of the rig — a bag
// or image files — by clustering bright pixels in normalised colour (core::learnColourClasses).
#include <cv_bridge/cv_bridge.h>
#include <opencv2/imgcodecs.hpp>
#include <rosbag/bag.h>
#include <rosbag/view.h>
#include <sensor_msgs/Image.h>

#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "mirror_mocap/core/colour_classes.h"
#include "mirror_mocap/core/output_files.h"
#include "mirror_mocap/ros/bag_files.h"
#include "command_line.h"
#include "tool_main.h"

using namespace mirror_mocap;
namespace po = boost::program_options;

namespace {

const char* kHead = R"(usage: train_colours [options] --output colours.yaml (--bag clip.bag | image...)

Learns marker colour classes from footage of the rig: collects the pixels whose brightest channel
reaches --brightness, clusters their normalised colours (R,G,B)/|(R,G,B)| into --classes classes
with k-means (k-means++ seeding, several restarts), then gives each class --samples samples
(k-means within the class) and writes a colours.yaml that ExtractionNodelet reads.
The input is either --bag or image files (any format OpenCV reads) as arguments.
)";

const char* kTail = "exit codes: 0 success, 1 runtime failure (unreadable input, ...), 2 bad options.\n";

// Counts and sizes: the old parser's ceiling, far above any real use.
constexpr int kMaxCount = 100000000;

struct Options {
  std::string bag, topic = "/camera/image_raw", output, reference, names;
  std::vector<std::string> images;
  int max_frames = 100, classes = 0, samples = 6, max_pixels = 200000;
  double brightness = 0.3;
  unsigned seed = 1;
};

Options parse(int argc, char** argv) {
  Options o;
  int seed = static_cast<int>(o.seed);
  po::options_description input = tools::optionGroup("input (--bag, or image files as arguments)");
  input.add_options()("bag", po::value(&o.bag)->value_name("FILE"), "a bag holding sensor_msgs/Image messages")(
      "topic", po::value(&o.topic)->default_value(o.topic)->value_name("NAME"), "the image topic in the bag")(
      "max-frames", tools::inRange(&o.max_frames, 1, kMaxCount)->default_value(o.max_frames)->value_name("N"),
      "use at most N images of the bag, evenly spread over it");
  po::options_description classes = tools::optionGroup("classes");
  classes.add_options()("classes", tools::inRange(&o.classes, 1, kMaxCount)->value_name("K"),
                        "number of classes (default 4, or the reference's count)")(
      "reference", po::value(&o.reference)->value_name("FILE"),
      "an existing colours.yaml: keep its class order and names, matching each learned class to the reference "
      "class with the nearest sample (best one-to-one assignment); prints how far each class moved")(
      "names", po::value(&o.names)->value_name("a,b,..."),
      "class names (without --reference); default: class0, class1, ... in hue order");
  po::options_description general = tools::optionGroup("options");
  general.add_options()("output", po::value(&o.output)->required()->value_name("FILE"), "the colours.yaml to write (required)")(
      "brightness",
      tools::withDefault(tools::checked<double>(
                             &o.brightness, [](const double& b) { return b > 0.0 && b <= 1.0; }, "a number in (0, 1]"),
                         o.brightness)
          ->value_name("T"),
      "brightness threshold, fraction of 255 (use at least the extraction threshold so that dim marker rims do "
      "not blur the classes)")("samples", tools::inRange(&o.samples, 1, kMaxCount)->default_value(o.samples)->value_name("S"),
                               "samples per class")(
      "max-pixels", tools::inRange(&o.max_pixels, 100, kMaxCount)->default_value(o.max_pixels)->value_name("N"),
      "cluster at most about N pixels (every k-th is taken)")(
      "seed", tools::inRange(&seed, 0, kMaxCount)->default_value(seed)->value_name("N"), "random seed of k-means");
  tools::addHelpOption(general);
  po::options_description visible = tools::optionGroup("");
  visible.add(input).add(classes).add(general);
  po::options_description hidden;
  hidden.add_options()("image", po::value(&o.images), "image files");
  po::positional_options_description positional;
  positional.add("image", -1);
  const tools::CommandLine line = tools::parseCommandLine(tools::arguments(argc, argv), visible, positional, hidden);
  if (line.help) {
    std::cout << tools::helpText(kHead, visible, kTail);
    std::exit(0);
  }
  o.seed = static_cast<unsigned>(seed);
  if (o.bag.empty() == o.images.empty()) throw tools::UsageError("give either --bag or image files");
  if (!o.reference.empty() && !o.names.empty()) throw tools::UsageError("--names and --reference exclude each other");
  return o;
}

// Loads the frames (BGR) to learn from.
std::vector<cv::Mat> loadFrames(const Options& o) {
  std::vector<cv::Mat> frames;
  if (!o.bag.empty()) {
    try {
      rosbag::Bag bag;
      openBagForReading(bag, o.bag, "the bag (--bag)");
      rosbag::View view(bag, rosbag::TopicQuery(o.topic));
      const std::uint32_t total = view.size();
      if (total == 0) throw std::runtime_error("bag '" + o.bag + "' has no messages on topic " + o.topic);
      const std::uint32_t every = std::max<std::uint32_t>(1, total / static_cast<std::uint32_t>(o.max_frames));
      std::uint32_t index = 0;
      for (const rosbag::MessageInstance& m : view) {
        if (index++ % every) continue;
        const sensor_msgs::ImageConstPtr image = m.instantiate<sensor_msgs::Image>();
        if (!image) throw std::runtime_error("topic " + o.topic + " in '" + o.bag + "' is not sensor_msgs/Image");
        frames.push_back(cv_bridge::toCvCopy(image, "bgr8")->image);
        if (static_cast<int>(frames.size()) >= o.max_frames) break;
      }
    } catch (const rosbag::BagException& e) {  // a chunk cut off or damaged
      throw std::runtime_error(bagReadError("the bag (--bag)", o.bag, e));
    }
  }
  for (const auto& file : o.images) {
    cv::Mat img = cv::imread(file, cv::IMREAD_COLOR);
    if (img.empty()) throw std::runtime_error("cannot read image '" + file + "'");
    frames.push_back(img);
  }
  return frames;
}

}  // namespace

int main(int argc, char** argv) {
  return tools::runReportingErrors("train_colours", [&] {
    const Options o = parse(argc, argv);
    core::OutputFiles files;
    files.addInput(o.bag, "the bag (--bag)");
    for (const std::string& image : o.images) files.addInput(image, "the image");
    files.addInput(o.reference, "the reference (--reference)");
    files.addOutput(o.output, "the colours file (--output)");
    std::vector<core::ColourClass> reference;
    if (!o.reference.empty()) reference = core::loadColourClasses(o.reference);
    core::ColourLearningOptions learning;
    learning.num_classes = o.classes ? o.classes : (reference.empty() ? 4 : static_cast<int>(reference.size()));
    learning.samples_per_class = o.samples;
    learning.seed = o.seed;
    if (!reference.empty() && learning.num_classes != static_cast<int>(reference.size()))
      throw std::runtime_error("--classes " + std::to_string(learning.num_classes) + " differs from the reference's " +
                               std::to_string(reference.size()) + " classes ('" + o.reference + "')");
    std::vector<std::string> names;
    if (!o.names.empty()) {
      std::stringstream ss(o.names);
      std::string n;
      while (std::getline(ss, n, ',')) names.push_back(n);
      if (static_cast<int>(names.size()) != learning.num_classes)
        throw std::runtime_error("--names gives " + std::to_string(names.size()) + " names for " +
                                 std::to_string(learning.num_classes) + " classes");
    }

    const std::vector<cv::Mat> frames = loadFrames(o);
    // Count first, then take every k-th bright pixel so that about max_pixels are clustered.
    std::size_t bright = 0;
    for (const auto& f : frames) {
      std::vector<Eigen::Vector3f> all;
      core::collectBrightColours(f, o.brightness, 1, all);
      bright += all.size();
    }
    const int stride = static_cast<int>(std::max<std::size_t>(1, bright / static_cast<std::size_t>(o.max_pixels)));
    std::vector<Eigen::Vector3f> colours;
    for (const auto& f : frames) core::collectBrightColours(f, o.brightness, stride, colours);
    std::printf("%zu frames, %zu bright pixels, clustering %zu\n", frames.size(), bright, colours.size());

    std::vector<int> counts;
    std::vector<core::ColourClass> classes = core::learnColourClasses(colours, learning, &counts);
    if (!reference.empty()) {
      const auto moved = core::matchToReference(classes, reference, &counts);
      for (size_t c = 0; c < classes.size(); ++c)
        std::printf("class %zu %-12s %8d px, mean %.3f from the reference's nearest sample\n", c, classes[c].name.c_str(),
                    counts[c], moved[c]);
    } else {
      for (size_t c = 0; c < classes.size(); ++c) {
        if (!names.empty()) classes[c].name = names[c];
        Eigen::Vector3d mean = Eigen::Vector3d::Zero();
        for (const auto& s : classes[c].samples) mean += s;
        mean.normalize();
        std::printf("class %zu %-12s %8d px, mean colour (%.3f, %.3f, %.3f)\n", c, classes[c].name.c_str(), counts[c], mean.x(),
                    mean.y(), mean.z());
      }
    }
    std::ostringstream comment;
    comment << "Learned by train_colours from "
            << (o.bag.empty() ? std::to_string(o.images.size()) + " image file(s)" : "'" + o.bag + "' " + o.topic) << ": "
            << colours.size() << " bright pixels (brightness >= " << o.brightness << "), " << learning.num_classes
            << " classes x " << learning.samples_per_class << " samples"
            << (reference.empty() ? "" : ", numbered as '" + o.reference + "'") << ".";
    files.write(o.output, [&](const std::string& path) { core::saveColourClasses(classes, path, comment.str()); });
    files.commit();
    std::printf("wrote %s\n", o.output.c_str());
    return 0;
  });
}
