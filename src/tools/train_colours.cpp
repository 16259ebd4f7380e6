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

using namespace mirror_mocap;

namespace {

const char* kUsage = R"(usage: train_colours [options] --output colours.yaml (--bag clip.bag | image...)

Learns marker colour classes from footage of the rig: collects the pixels whose brightest channel
reaches --brightness, clusters their normalised colours (R,G,B)/|(R,G,B)| into --classes classes
with k-means (k-means++ seeding, several restarts), then gives each class --samples samples
(k-means within the class) and writes a colours.yaml that ExtractionNodelet reads.

input (one of):
  --bag FILE          a bag holding sensor_msgs/Image messages
  --topic NAME        the image topic in the bag (default /camera/image_raw)
  --max-frames N      use at most N images of the bag, evenly spread over it (default 100)
  image...            image files (any format OpenCV reads)

classes:
  --classes K         number of classes (default 4, or the reference's count)
  --reference FILE    an existing colours.yaml: keep its class order and names, matching each
                      learned class to the reference class with the nearest sample (best
                      one-to-one assignment); prints how far each class moved
  --names a,b,...     class names (without --reference); default: class0, class1, ... in hue order

options:
  --output FILE       the colours.yaml to write (required)
  --brightness T      brightness threshold, fraction of 255 (default 0.3; use at least the
                      extraction threshold so that dim marker rims do not blur the classes)
  --samples S         samples per class (default 6)
  --max-pixels N      cluster at most about N pixels (default 200000; every k-th is taken)
  --seed N            random seed of k-means (default 1)
  --help              this text
)";

struct Options {
  std::string bag, topic = "/camera/image_raw", output, reference, names;
  std::vector<std::string> images;
  int max_frames = 100, classes = 0, samples = 6, max_pixels = 200000;
  double brightness = 0.3;
  unsigned seed = 1;
};

[[noreturn]] void usageError(const std::string& why) {
  std::cerr << "train_colours: " << why << "\n\n" << kUsage;
  std::exit(2);
}

int toInt(const std::string& option, const std::string& value, int min) {
  char* end = nullptr;
  const long v = std::strtol(value.c_str(), &end, 10);
  if (value.empty() || *end || v < min || v > 100000000) usageError(option + " expects an integer >= " + std::to_string(min) + ", got '" + value + "'");
  return static_cast<int>(v);
}

Options parse(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) usageError(a + " needs a value");
      return argv[++i];
    };
    if (a == "--help" || a == "-h") {
      std::cout << kUsage;
      std::exit(0);
    } else if (a == "--bag") o.bag = value();
    else if (a == "--topic") o.topic = value();
    else if (a == "--max-frames") o.max_frames = toInt(a, value(), 1);
    else if (a == "--classes") o.classes = toInt(a, value(), 1);
    else if (a == "--reference") o.reference = value();
    else if (a == "--names") o.names = value();
    else if (a == "--output") o.output = value();
    else if (a == "--samples") o.samples = toInt(a, value(), 1);
    else if (a == "--max-pixels") o.max_pixels = toInt(a, value(), 100);
    else if (a == "--seed") o.seed = static_cast<unsigned>(toInt(a, value(), 0));
    else if (a == "--brightness") {
      const std::string v = value();
      char* end = nullptr;
      o.brightness = std::strtod(v.c_str(), &end);
      if (v.empty() || *end || !(o.brightness > 0.0 && o.brightness <= 1.0)) usageError("--brightness expects a number in (0, 1], got '" + v + "'");
    } else if (!a.empty() && a[0] == '-') usageError("unknown option " + a);
    else o.images.push_back(a);
  }
  if (o.output.empty()) usageError("--output is required");
  if (o.bag.empty() == o.images.empty()) usageError("give either --bag or image files");
  if (!o.reference.empty() && !o.names.empty()) usageError("--names and --reference exclude each other");
  return o;
}

// Loads the frames (BGR) to learn from.
std::vector<cv::Mat> loadFrames(const Options& o) {
  std::vector<cv::Mat> frames;
  if (!o.bag.empty()) {
    rosbag::Bag bag(o.bag, rosbag::bagmode::Read);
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
  const Options o = parse(argc, argv);
  try {
    std::vector<core::ColourClass> reference;
    if (!o.reference.empty()) reference = core::loadColourClasses(o.reference);
    core::ColourLearningOptions learning;
    learning.num_classes = o.classes ? o.classes : (reference.empty() ? 4 : static_cast<int>(reference.size()));
    learning.samples_per_class = o.samples;
    learning.seed = o.seed;
    if (!reference.empty() && learning.num_classes != static_cast<int>(reference.size()))
      throw std::runtime_error("--classes " + std::to_string(learning.num_classes) + " differs from the reference's " +
                               std::to_string(reference.size()) + " classes");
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
        std::printf("class %zu %-12s %8d px, mean colour (%.3f, %.3f, %.3f)\n", c, classes[c].name.c_str(), counts[c],
                    mean.x(), mean.y(), mean.z());
      }
    }
    std::ostringstream comment;
    comment << "Learned by train_colours from " << (o.bag.empty() ? std::to_string(o.images.size()) + " image file(s)" : "'" + o.bag + "' " + o.topic)
            << ": " << colours.size() << " bright pixels (brightness >= " << o.brightness << "), "
            << learning.num_classes << " classes x " << learning.samples_per_class << " samples"
            << (reference.empty() ? "" : ", numbered as '" + o.reference + "'") << ".";
    core::saveColourClasses(classes, o.output, comment.str());
    std::printf("wrote %s\n", o.output.c_str());
  } catch (const std::exception& e) {
    std::cerr << "train_colours: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
