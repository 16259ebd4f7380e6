// init_layout: a marker layout from a person's own footage (Lin & Ouhyoung 2005, Sect. 3.2 and
// Sect. 5.1 step 1), for process and track.launch.
//   rosrun mirror_mocap init_layout CLIP --rig R --colours C [--head-colour K | --head-pixels x,y ... |
//       --pick] [--scan face.obj|.ply --pairs pairs.yaml] --out layout.yaml [--image first.png]
#include <ros/time.h>

#include <opencv2/highgui.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <assimp/postprocess.h>
#include <assimp/scene.h>
#include <assimp/Importer.hpp>
#include <tiny_obj_loader.h>

#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <string>
#include <vector>

#include "mirror_mocap/core/colour_classes.h"
#include "mirror_mocap/core/scan_registration.h"
#include "mirror_mocap/ros/package_paths.h"
#include "command_line.h"
#include "mirror_mocap/core/output_files.h"
#include "layout_initialisation.h"

namespace {

using namespace mirror_mocap;
namespace po = boost::program_options;
using tools::UsageError;

const char* kHead =
    "usage: rosrun mirror_mocap init_layout CLIP --rig R --colours C --out layout.yaml [options]\n"
    "\n"
    "Finds every marker's neutral position and the rigid head markers from the first frames of CLIP (a\n"
    "bag, a video, a folder / glob / list of images): a neutral face whose head moves slowly right-up,\n"
    "right-down, left-up and left-down. The head markers come from --head-colour (or head_colour in the\n"
    "colours file), --head-pixels, --pick, or, without any of them, automatically: the largest\n"
    "well-spread set of markers that stays rigid once the face moves after the neutral frames.\n"
    "With --scan and --pairs the first frame's correspondences come from a 3D scan of the face instead\n"
    "(registered by the pairs, each frontal marker cast onto it and mirrored into the side views).\n"
    "Prints a report and writes the layout (and with --image the first frame with every id drawn).\n";

const char* kTail =
    "exit codes: 0 layout written, 1 no layout (bad footage or designation: the message says what to do),\n"
    "2 bad options.\n";

struct Options {
  tools::ClipInput clip;
  std::string rig, colours, out, image, scan, pairs;
  int head_colour = -1;
  std::vector<std::string> head_pixels;
  bool pick = false;
  core::LayoutInitOptions init;
};

Eigen::Vector2d parsePixel(const std::string& token) {
  const std::size_t comma = token.find(',');
  if (comma == std::string::npos) throw UsageError("option '--head-pixels' needs pixels as x,y, got '" + token + "'");
  const auto inImage = [](const double& v) { return std::isfinite(v) && v >= 0.0 && v <= 1e5; };
  return Eigen::Vector2d(tools::number<double>("--head-pixels", token.substr(0, comma), inImage, "x,y pixels >= 0"),
                         tools::number<double>("--head-pixels", token.substr(comma + 1), inImage, "x,y pixels >= 0"));
}

Options parse(int argc, char** argv) {
  Options o;
  o.clip.frames.start_stamp = 1.0;
  bool accept_motion = false;
  po::options_description options = tools::optionGroup("options");
  options.add_options()("out", po::value(&o.out)->required()->value_name("FILE"), "the marker layout to write (required)")(
      "rig", po::value(&o.rig)->value_name("FILE"), "rig file (default: the package's config/rig.yaml)")(
      "colours", po::value(&o.colours)->value_name("FILE"), "colour classes (default: config/colours.yaml)")(
      "head-colour", tools::atLeast(&o.head_colour, 0)->value_name("K"),
      "the head markers wear colour class K, no facial marker does (default: the colours file's head_colour)")(
      "head-pixels", po::value(&o.head_pixels)->multitoken()->value_name("x,y ..."),
      "the head markers' pixels in the frontal view of the first frame (at least 4)")(
      "pick", po::bool_switch(&o.pick), "click the head markers in the first frame (needs a display)")(
      "scan", po::value(&o.scan)->value_name("FILE"), "a 3D scan of the face, metres: OBJ or PLY mesh (needs --pairs)")(
      "pairs", po::value(&o.pairs)->value_name("FILE"),
      "YAML pairs: a marker's frontal pixel in the first frame and the same point on the scan (vertex or point), "
      "at least 4")("image", po::value(&o.image)->value_name("FILE"),
                    "write the first frame, enlarged, with every marker's id drawn (PNG; head markers in yellow)")(
      "neutral-frames", tools::atLeast(&o.init.auto_init.frames, 10)->default_value(o.init.auto_init.frames)->value_name("N"),
      "frames of the neutral start")(
      "watch-frames", tools::atLeast(&o.init.rigidity_frames, 10)->default_value(o.init.rigidity_frames)->value_name("N"),
      "automatic head markers: frames after the neutral ones watched for rigidity")(
      "rigidity",
      tools::withDefault(tools::inRange(&o.init.rigidity_tolerance, 1e-5, 0.01), o.init.rigidity_tolerance)->value_name("M"),
      "automatic head markers: their mutual distances stay within this, metres")(
      "accept-motion", po::bool_switch(&accept_motion),
      "a face that moves during the neutral frames is a warning, not an error (the moving markers are missing)")(
      "image-topic", po::value(&o.clip.image_topic)->default_value(o.clip.image_topic)->value_name("T"), "image topic of a bag")(
      "fps", tools::finite(&o.clip.frames.fps)->value_name("F"), "videos and images: frames per second, Hz");
  tools::addHelpOption(options);
  const tools::CommandLine line = tools::parseClipCommandLine(argc, argv, options, &o.clip.inputs, kHead, kTail);
  const int ways = line.given("head-colour") + line.given("head-pixels") + o.pick;
  if (ways > 1) throw UsageError("give one of --head-colour, --head-pixels and --pick");
  if (o.scan.empty() != o.pairs.empty()) throw UsageError("--scan and --pairs go together");
  o.init.accept_motion = accept_motion;
  if (o.rig.empty()) o.rig = defaultConfigFile("rig.yaml");
  if (o.colours.empty()) o.colours = defaultConfigFile("colours.yaml");
  for (const std::string& token : o.head_pixels) o.init.head_pixels.push_back(parsePixel(token));
  if (line.given("head-colour")) {
    o.init.head_source = core::HeadMarkerSource::Colour;
    o.init.head_colour = o.head_colour;
  } else if (line.given("head-pixels")) {
    o.init.head_source = core::HeadMarkerSource::Pixels;
  }
  return o;
}

// The first frame of the clip as BGR.
cv::Mat firstFrame(const tools::ClipInput& clip) {
  cv::Mat first;
  tools::forEachClipImage(clip, [&](const cv::Mat& image, core::PixelFormat format, double, std::uint32_t) {
    if (format == core::PixelFormat::Rgb8) {
      cv::cvtColor(image, first, cv::COLOR_RGB2BGR);
    } else {
      first = image.clone();
    }
    return false;
  });
  if (first.empty()) throw std::runtime_error("the clip has no image");
  return first;
}

// Clicks on the first frame (highgui): left button adds a pixel, Enter or Esc ends.
std::vector<Eigen::Vector2d> pickPixels(const cv::Mat& first) {
  const char* display = std::getenv("DISPLAY");
  if (display == nullptr || *display == '\0') {
    throw std::runtime_error(
        "--pick needs a display (DISPLAY is not set): give the head markers' pixels with "
        "--head-pixels x,y ... instead (write the first frame with --image and read them off it)");
  }
  std::vector<Eigen::Vector2d> pixels;
  const std::string window = "init_layout: click the head markers, then press Enter";
  cv::namedWindow(window, cv::WINDOW_AUTOSIZE);
  cv::setMouseCallback(
      window,
      [](int event, int x, int y, int, void* data) {
        if (event == cv::EVENT_LBUTTONDOWN) static_cast<std::vector<Eigen::Vector2d>*>(data)->emplace_back(x, y);
      },
      &pixels);
  for (;;) {
    cv::Mat shown = first.clone();
    for (const Eigen::Vector2d& p : pixels) cv::circle(shown, cv::Point(p.x(), p.y()), 6, cv::Scalar(0, 255, 255), 1);
    cv::imshow(window, shown);
    const int key = cv::waitKey(30);
    if (key == 13 || key == 10 || key == 27) break;
  }
  cv::destroyWindow(window);
  return pixels;
}

// A scan mesh: OBJ through tinyobjloader (vertices in the file's order, as pairs name them), PLY
// through Assimp.
core::ScanMesh loadScan(const std::string& path) {
  core::ScanMesh scan;
  const std::string ext = path.size() > 4 ? path.substr(path.size() - 4) : "";
  if (ext == ".obj" || ext == ".OBJ") {
    tinyobj::ObjReader reader;
    tinyobj::ObjReaderConfig config;
    config.triangulate = true;
    if (!reader.ParseFromFile(path, config)) throw std::runtime_error("scan '" + path + "': " + reader.Error());
    const std::vector<tinyobj::real_t>& v = reader.GetAttrib().vertices;
    for (std::size_t i = 0; i + 2 < v.size(); i += 3) scan.vertices.emplace_back(v[i], v[i + 1], v[i + 2]);
    for (const tinyobj::shape_t& shape : reader.GetShapes()) {
      const auto& idx = shape.mesh.indices;
      for (std::size_t i = 0; i + 2 < idx.size(); i += 3) {
        scan.triangles.push_back({idx[i].vertex_index, idx[i + 1].vertex_index, idx[i + 2].vertex_index});
      }
    }
    return scan;
  }
  if (ext != ".ply" && ext != ".PLY") throw std::runtime_error("scan '" + path + "': give an .obj or .ply file");
  Assimp::Importer importer;
  const aiScene* scene = importer.ReadFile(path, aiProcess_Triangulate | aiProcess_JoinIdenticalVertices);
  if (!scene) throw std::runtime_error("scan '" + path + "': " + importer.GetErrorString());
  for (unsigned m = 0; m < scene->mNumMeshes; ++m) {
    const aiMesh* mesh = scene->mMeshes[m];
    const int base = static_cast<int>(scan.vertices.size());
    for (unsigned i = 0; i < mesh->mNumVertices; ++i) {
      scan.vertices.emplace_back(mesh->mVertices[i].x, mesh->mVertices[i].y, mesh->mVertices[i].z);
    }
    for (unsigned f = 0; f < mesh->mNumFaces; ++f) {
      const aiFace& face = mesh->mFaces[f];
      if (face.mNumIndices == 3) {
        scan.triangles.push_back({base + static_cast<int>(face.mIndices[0]), base + static_cast<int>(face.mIndices[1]),
                                  base + static_cast<int>(face.mIndices[2])});
      }
    }
  }
  return scan;
}

// The first frame with every marker's id at its frontal image (head markers in yellow).
cv::Mat drawIds(const cv::Mat& first, const core::MarkerLayout& layout, const core::LayoutInitReport& report,
                const core::CameraModel& camera) {
  // Enlarged (whole pixels) so that ids of dense layouts stay legible; pixel (x, y) of the frame is
  // at (scale x, scale y) in the picture.
  const int scale = first.cols < 1280 ? 3 : 1;
  cv::Mat image;
  cv::resize(first, image, cv::Size(), scale, scale, cv::INTER_NEAREST);
  for (const core::MarkerSpec& s : layout.markers) {
    const Eigen::Vector3d p = report.camera_from_head * s.neutral_position;
    if (p.z() <= 0.0) continue;
    const Eigen::Vector2d px = scale * camera.project(p);
    const cv::Scalar colour = s.head_marker ? cv::Scalar(0, 255, 255) : cv::Scalar(255, 255, 255);
    cv::circle(image, cv::Point(px.x(), px.y()), 2 * scale, colour, 1);
    cv::putText(image, std::to_string(s.id), cv::Point(px.x() + 2 * scale, px.y() - scale), cv::FONT_HERSHEY_PLAIN, 0.3 * scale,
                colour, 1);
  }
  return image;
}

int run(Options& o) {
  // No output may be an input; both appear only once the layout has been made.
  core::OutputFiles files;
  for (const std::string& in : o.clip.inputs) files.addInput(in, "the clip");
  files.addInput(o.rig, "the rig file (--rig)");
  files.addInput(o.colours, "the colours file (--colours)");
  files.addInput(o.scan, "the scan (--scan)");
  files.addInput(o.pairs, "the pairs file (--pairs)");
  files.addOutput(o.out, "the layout (--out)");
  if (!o.image.empty()) files.addOutput(o.image, "the picture (--image)");
  core::PipelineConfig config;
  config.rig = core::loadRig(o.rig);
  config.colours = core::loadColourClasses(o.colours);
  if (o.init.head_source == core::HeadMarkerSource::Automatic && !o.pick && core::useHeadColourOf(o.colours, o.init)) {
    std::printf("init_layout: head markers: colour class %d (head_colour of %s)\n", o.init.head_colour, o.colours.c_str());
  }
  if (o.init.head_source == core::HeadMarkerSource::Colour && o.init.head_colour >= static_cast<int>(config.colours.size())) {
    throw UsageError("option '--head-colour' needs a class of " + o.colours + " (0.." +
                     std::to_string(config.colours.size() - 1) + "), got '" + std::to_string(o.init.head_colour) + "'");
  }
  cv::Mat first;
  if (o.pick) {
    o.init.head_pixels = pickPixels(firstFrame(o.clip));
    o.init.head_source = core::HeadMarkerSource::Pixels;
    if (o.init.head_pixels.empty()) throw std::runtime_error("no head marker was clicked");
  }
  core::LayoutInitReport report;
  std::function<void(core::LayoutInitialiser&)> from_scan;
  core::ScanResult scan_result;
  if (!o.scan.empty()) {
    if (o.init.head_source == core::HeadMarkerSource::Automatic) o.init.rigidity_frames = std::max(o.init.rigidity_frames, 10);
    const core::ScanMesh scan = loadScan(o.scan);
    core::checkScanUnits(scan, o.scan);
    const std::vector<core::ScanPair> pairs = core::loadScanPairs(o.pairs);
    from_scan = [&, scan, pairs](core::LayoutInitialiser& initialiser) {
      scan_result = core::markersFromScan(scan, pairs, config.rig, initialiser.firstBlobs(), initialiser.firstCandidates());
      initialiser.setFirstFrameMarkers(scan_result.markers);
    };
  }
  const core::MarkerLayout layout = tools::initialiseLayoutFromClip(o.clip, config, o.init, &report, &first, from_scan);
  if (!o.scan.empty()) {
    std::printf(
        "init_layout: scan registered by %zu pairs, RMS residual %.3f mm; %zu frontal blobs, %zu cast onto the "
        "scan, %zu matched in a mirror\n",
        scan_result.pair_residuals.size(), 1e3 * scan_result.registration_rms, scan_result.frontal_blobs, scan_result.cast,
        scan_result.matched);
  }
  tools::printInitReport(std::cout, "init_layout", report, layout);
  files.write(o.out, [&](const std::string& path) { core::saveLayout(layout, path); });
  if (!o.image.empty()) {
    const cv::Mat picture = drawIds(first, layout, report, config.rig.camera);
    // Encoded by the output's own extension (its temporary file has none).
    const std::size_t dot = o.image.find_last_of('.');
    if (dot == std::string::npos)
      throw std::runtime_error("cannot encode a picture as '" + o.image + "' (give --image a .png or .jpg name)");
    const std::string format = o.image.substr(dot);
    files.write(o.image, [&](const std::string& path) { core::writeImageFile(path, "picture", picture, format); });
  }
  files.commit();
  std::printf("init_layout: layout of %zu markers written to %s\n", layout.markers.size(), o.out.c_str());
  if (!o.image.empty()) std::printf("init_layout: first frame with the ids drawn written to %s\n", o.image.c_str());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  ros::Time::init();
  Options options;
  try {
    options = parse(argc, argv);
  } catch (const UsageError& e) {
    return tools::reportUsageError(std::cerr, "init_layout", e.what());
  }
  try {
    return run(options);
  } catch (const UsageError& e) {
    return tools::reportUsageError(std::cerr, "init_layout", e.what());
  } catch (const core::OutputClash& e) {
    return tools::reportUsageError(std::cerr, "init_layout", e.what());
  } catch (const core::InitialisationError& e) {
    std::cerr << "init_layout: no layout written: " << e.what() << "\n";
    return 1;
  } catch (const std::exception& e) {
    std::cerr << "init_layout: error: " << e.what() << "\n";
    return 1;
  }
}
