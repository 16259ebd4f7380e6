// convert_config: rewrites a rig, colours or marker layout file, e.g. one in OpenCV's YAML dialect
// ('%YAML:1.0', '{ id:0, name:m000 }'), as standard YAML that every YAML reader reads to the values
// the package reads.
//
//   rosrun mirror_mocap convert_config OLD NEW [--kind rig|colours|layout]
//
// The kind is found from the top-level keys unless given. NEW is written through a temporary file
// renamed over it; NEW may not be OLD. Colour samples are written normalised (as they are read);
// comments are not kept. Exit status 0 on success, 1 on failure, 2 on a usage error.
#include <boost/program_options.hpp>

#include <fstream>
#include <iostream>
#include <iterator>
#include <string>

#include "mirror_mocap/core/colour_classes.h"
#include "mirror_mocap/core/marker_layout.h"
#include "mirror_mocap/core/output_files.h"
#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/core/yaml_io.h"
#include "tool_main.h"

namespace po = boost::program_options;
using namespace mirror_mocap::core;

namespace {

// The kind from the top-level keys (the loaders then check the rest).
std::string kindOf(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error("'" + path + "': cannot be opened");
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  YAML::Node root;
  try {
    root = YAML::Load(normaliseOpenCvYaml(text).text);
  } catch (const YAML::Exception& e) {
    throw std::runtime_error("'" + path + "': not valid YAML: " + std::string(e.what()));
  }
  if (root.IsMap()) {
    if (root["camera"]) return "rig";
    if (root["classes"]) return "colours";
    if (root["markers"]) return "layout";
  }
  throw std::runtime_error("'" + path +
                           "': neither a rig (camera:), colours (classes:) nor layout (markers:) file; "
                           "give --kind");
}

}  // namespace

int main(int argc, char** argv) {
  std::string old_path, new_path, kind = "auto";
  po::options_description visible("options");
  visible.add_options()("help,h", "this help")("kind", po::value<std::string>(&kind)->default_value("auto"),
                                               "rig, colours, layout or auto (from the top-level keys)");
  po::options_description all;
  all.add(visible).add_options()("old", po::value<std::string>(&old_path)->required(), "the file to read")(
      "new", po::value<std::string>(&new_path)->required(), "the file to write");
  po::positional_options_description positional;
  positional.add("old", 1).add("new", 1);
  const std::string usage =
      "usage: convert_config OLD NEW [--kind rig|colours|layout]\n"
      "Rewrites a rig, colours or marker layout file (e.g. in OpenCV's YAML dialect) as "
      "standard YAML.\n";
  po::variables_map vm;
  try {
    po::store(po::command_line_parser(argc, argv).options(all).positional(positional).run(), vm);
    if (vm.count("help")) {
      std::cout << usage << visible;
      return 0;
    }
    po::notify(vm);
  } catch (const po::error& e) {
    std::cerr << "convert_config: " << e.what() << "\n" << usage << visible;
    return 2;
  }
  if (kind != "auto" && kind != "rig" && kind != "colours" && kind != "layout") {
    std::cerr << "convert_config: --kind must be rig, colours, layout or auto, not '" << kind << "'\n";
    return 2;
  }
  return mirror_mocap::tools::runReportingErrors("convert_config", [&] {
    // NEW may not be OLD (the same file, also through a link): it is checked before anything is read.
    OutputFiles files;
    files.addInput(old_path, "OLD");
    files.addOutput(new_path, "NEW");
    if (kind == "auto") kind = kindOf(old_path);
    suppressOpenCvDialectWarning(old_path);  // this tool is what the warning recommends
    if (kind == "rig") {
      const RigConfig rig = loadRig(old_path);
      files.write(new_path, [&](const std::string& path) { saveRig(rig, path); });
    } else if (kind == "colours") {
      const std::vector<ColourClass> classes = loadColourClasses(old_path);
      files.write(new_path, [&](const std::string& path) {
        saveColourClasses(classes, path, "Converted from " + old_path + " by convert_config.");
      });
    } else {
      const MarkerLayout layout = loadLayout(old_path);
      files.write(new_path, [&](const std::string& path) { saveLayout(layout, path); });
    }
    files.commit();
    std::cout << "convert_config: wrote " << kind << " file '" << new_path << "'\n";
    return 0;
  });
}
