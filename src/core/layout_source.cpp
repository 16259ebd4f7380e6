#include "mirror_mocap/core/layout_source.h"

#include <fstream>

namespace mirror_mocap {
namespace core {

std::string clipStem(const std::string& clip) {
  std::string stem = clip;
  while (stem.size() > 1 && stem.back() == '/') stem.pop_back();
  std::size_t slash = stem.find_last_of('/');
  const std::size_t start_of_name = slash == std::string::npos ? 0 : slash + 1;
  if (stem.find_first_of("*?[", start_of_name) != std::string::npos) {
    // A pattern of image files (frames/*.png): its folder's stem, as for the folder itself.
    if (slash == std::string::npos) return "";
    stem.resize(slash);
    while (stem.size() > 1 && stem.back() == '/') stem.pop_back();
    slash = stem.find_last_of('/');
    const std::string folder = stem.substr(slash == std::string::npos ? 0 : slash + 1);
    if (folder.empty() || folder == "." || folder == "..") return "";  // no name of its own
  }
  const std::size_t dot = stem.find_last_of('.');
  // A dot that starts the last component (".hidden", "./") is not an extension.
  const std::size_t start = slash == std::string::npos ? 0 : slash + 1;
  if (dot != std::string::npos && dot > start) stem.resize(dot);
  return stem;
}

LayoutChoice chooseLayoutSource(const std::string& given, const std::string& clip, bool builtin_rig,
                                const std::string& builtin_layout, const std::function<bool(const std::string&)>& exists) {
  const std::function<bool(const std::string&)> file_exists =
      exists ? exists : [](const std::string& path) { return std::ifstream(path).good(); };
  LayoutChoice choice;
  if (!given.empty()) {
    choice.source = LayoutSource::Given;
    choice.path = given;
    choice.reason = "the layout given: " + given;
    return choice;
  }
  const std::string stem = clipStem(clip);
  if (!stem.empty() && file_exists(stem + ".layout.yaml")) {
    choice.source = LayoutSource::BesideClip;
    choice.path = stem + ".layout.yaml";
    choice.reason = "the clip's own layout beside it: " + choice.path;
    return choice;
  }
  if (builtin_rig) {
    choice.source = LayoutSource::BuiltIn;
    choice.path = builtin_layout;
    choice.reason = "the built-in simulated face's layout on the built-in simulated rig: " + builtin_layout;
    return choice;
  }
  choice.source = LayoutSource::Initialise;
  choice.reason = stem.empty() ? "no layout given, and a rig of one's own: initialised from the stream's neutral start"
                               : "no layout given and no " + stem +
                                     ".layout.yaml beside the clip, and a rig of one's own: "
                                     "initialised from the clip's neutral start";
  return choice;
}

}  // namespace core
}  // namespace mirror_mocap
