// What init_layout and process share: the images of a clip (a bag's image topic, a video, image
// files) and the initialisation of a marker layout from them (core::LayoutInitialiser), with its
// report.
#pragma once

#include <rosbag/bag.h>
#include <rosbag/view.h>
#include <sensor_msgs/Image.h>

#include <opencv2/imgproc.hpp>

#include <cstdio>
#include <functional>
#include <memory>
#include <ostream>
#include <stdexcept>
#include <string>
#include <vector>

#include "mirror_mocap/core/layout_init.h"
#include "mirror_mocap/core/frame_source.h"

namespace mirror_mocap {
namespace tools {

struct ClipInput {
  std::vector<std::string> inputs;  // one bag, one video, or image files / a folder / a glob
  std::string image_topic = "/camera/image_raw";
  core::FrameSourceOptions frames;
};

inline bool isBagFile(const std::string& path) { return path.size() > 4 && path.compare(path.size() - 4, 4, ".bag") == 0; }

// Calls visit(image, format, stamp, index) for the clip's images in order until it returns false.
inline void forEachClipImage(const ClipInput& clip,
                             const std::function<bool(const cv::Mat&, core::PixelFormat, double, std::uint32_t)>& visit) {
  if (isBagFile(clip.inputs.front())) {
    rosbag::Bag bag;
    try {
      bag.open(clip.inputs.front(), rosbag::bagmode::Read);
    } catch (const rosbag::BagException& e) {
      throw std::runtime_error("cannot read clip '" + clip.inputs.front() + "': " + e.what());
    }
    rosbag::View images(bag, rosbag::TopicQuery(std::vector<std::string>{clip.image_topic}));
    std::uint32_t index = 0;
    for (const rosbag::MessageInstance& m : images) {
      const sensor_msgs::Image::ConstPtr image = m.instantiate<sensor_msgs::Image>();
      if (!image) throw std::runtime_error(clip.image_topic + " does not hold sensor_msgs/Image messages");
      core::PixelFormat format;
      if (!core::pixelFormatFromEncoding(image->encoding, &format)) {
        throw std::runtime_error(clip.image_topic + ": unsupported encoding '" + image->encoding + "'");
      }
      // The message's pixels where they lie (no codec library: cv_bridge would bring OpenCV's).
      const int channels = core::channelsOf(format);
      if (image->step < static_cast<std::uint64_t>(image->width) * channels ||
          image->data.size() < static_cast<std::uint64_t>(image->step) * image->height) {
        throw std::runtime_error(clip.image_topic + ": an image whose " + std::to_string(image->data.size()) + " bytes (step " +
                                 std::to_string(image->step) + ") do not hold its " + std::to_string(image->height) +
                                 " rows of " + std::to_string(image->width) + " pixels");
      }
      const cv::Mat pixels(static_cast<int>(image->height), static_cast<int>(image->width), CV_8UC(channels),
                           const_cast<std::uint8_t*>(image->data.data()), image->step);
      if (!visit(pixels, format, image->header.stamp.toSec(), index++)) return;
    }
    return;
  }
  const std::unique_ptr<core::FrameSource> source = core::openFrameSource(clip.inputs, clip.frames);
  core::SourceFrame frame;
  while (source->next(frame)) {
    if (!visit(frame.image, core::PixelFormat::Bgr8, frame.stamp, frame.index)) return;
  }
}

// Runs the initialisation over the clip's first frames. `first_image` (optional) gets the first
// frame as BGR. Throws core::InitialisationError (bad footage) or std::runtime_error.
// `after_first` (optional) runs once the first frame is in (a scan's markers are set there).
inline core::MarkerLayout initialiseLayoutFromClip(const ClipInput& clip, const core::PipelineConfig& config,
                                                   const core::LayoutInitOptions& options, core::LayoutInitReport* report,
                                                   cv::Mat* first_image = nullptr,
                                                   const std::function<void(core::LayoutInitialiser&)>& after_first = {}) {
  core::LayoutInitialiser initialiser(config, options);
  forEachClipImage(clip, [&](const cv::Mat& image, core::PixelFormat format, double stamp, std::uint32_t index) {
    if (image.cols != config.rig.camera.width() || image.rows != config.rig.camera.height()) {
      throw std::runtime_error("frame " + std::to_string(index) + ": image size " + std::to_string(image.cols) + "x" +
                               std::to_string(image.rows) + " differs from the rig's camera (" +
                               std::to_string(config.rig.camera.width()) + "x" + std::to_string(config.rig.camera.height()) +
                               ")");
    }
    if (first_image && index == 0) {
      if (format == core::PixelFormat::Rgb8) {
        cv::cvtColor(image, *first_image, cv::COLOR_RGB2BGR);
      } else {
        *first_image = image.clone();
      }
    }
    initialiser.addImage(image, format, stamp, index);
    if (index == 0 && after_first) after_first(initialiser);
    return !initialiser.ready();
  });
  return initialiser.run(report);
}

// The report: markers found, views per marker, suspected ghosts, head markers and their rigidity.
inline void printInitReport(std::ostream& out, const std::string& tool, const core::LayoutInitReport& r,
                            const core::MarkerLayout& layout) {
  char line[512];
  std::snprintf(line, sizeof(line), "%s: %zu neutral frames%s; %zu frontal blobs in the first frame\n", tool.c_str(),
                r.neutral_frames,
                r.watched_frames ? (" + " + std::to_string(r.watched_frames) + " watched for rigid head markers").c_str() : "",
                r.first_frame_blobs);
  out << line;
  std::snprintf(line, sizeof(line),
                "%s: markers found: %zu (%zu head, %zu facial) from %zu clusters (rejected: %zu too rarely seen, %zu "
                "spread out, %zu duplicates)\n",
                tool.c_str(), r.markers, r.head_markers, r.markers - r.head_markers, r.stats.clusters, r.stats.rejected_support,
                r.stats.rejected_spread, r.stats.rejected_duplicate);
  out << line;
  std::size_t both = 0, left = 0, right = 0;
  double frames = 0.0;
  for (const core::InitMarkerViews& v : r.views) {
    frames += v.frames;
    if (v.both * 2 > v.frames) {
      ++both;
    } else if (v.left >= v.right) {
      ++left;
    } else {
      ++right;
    }
  }
  std::snprintf(line, sizeof(line),
                "%s: views per marker: %zu mostly in both mirrors, %zu mostly in the left only, %zu in the right only; "
                "found in %.1f of %zu neutral frames on average\n",
                tool.c_str(), both, left, right, r.views.empty() ? 0.0 : frames / r.views.size(), r.neutral_frames);
  out << line;
  std::snprintf(line, sizeof(line), "%s: suspected ghosts (sharing their frontal blob with another marker): %zu\n", tool.c_str(),
                r.suspected_ghosts);
  out << line;
  std::string ids;
  for (std::size_t k = 0; k < r.head_ids.size(); ++k) {
    if (k == 8 && r.head_ids.size() > 10) {  // a long list: its first and last
      k = r.head_ids.size() - 1;
      ids += ", ...";
    }
    const int i = layout.indexOf(r.head_ids[k]);
    ids += (ids.empty() ? "" : ", ") + (i >= 0 ? layout.markers[i].name : std::to_string(r.head_ids[k]));
  }
  std::snprintf(line, sizeof(line),
                "%s: head markers: %zu (%s); their distances changed by at most %.3f mm (%s), %.1f mm "
                "across their main axis\n",
                tool.c_str(), r.head_markers, ids.c_str(), 1e3 * r.head_rigidity,
                r.watched_frames ? "over the watched frames" : "90th percentile over the neutral frames", 1e3 * r.head_spread);
  out << line;
  std::snprintf(line, sizeof(line), "%s: frontal markers with a mirror partner left unexplained: %.1f %%\n", tool.c_str(),
                100.0 * r.unexplained);
  out << line;
  for (const std::string& w : r.warnings) out << tool << ": warning: " << w << "\n";
}

}  // namespace tools
}  // namespace mirror_mocap
