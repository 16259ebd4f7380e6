// Which marker layout a run uses, decided once for `process` and the tracking nodelet
// (track.launch): the layout named by the user; else the clip's own, CLIP.layout.yaml beside it
// (clip.bag / clip.mp4 -> clip.layout.yaml, frames/ and frames/*.png -> frames.layout.yaml); else, on the built-in
// simulated rig, the built-in simulated face's layout; else one initialised from the footage's
// neutral start.
#pragma once

#include <functional>
#include <string>

namespace mirror_mocap {
namespace core {

enum class LayoutSource { Given, BesideClip, BuiltIn, Initialise };

struct LayoutChoice {
  LayoutSource source = LayoutSource::Initialise;
  std::string path;    // the layout file to read; empty for Initialise
  std::string reason;  // why, for the log: "layout.yaml given", "clip.layout.yaml beside the clip", ...
};

// A clip's stem: its path without the extension of its last component and without trailing
// slashes (clip.bag -> clip, frames/ -> frames); for a pattern of image files (glob characters in
// its last component) its folder's (frames/*.png -> frames, as frames/); empty for an empty path
// (a live camera) and for a pattern in a folder without a name of its own (*.png, ./*.png).
std::string clipStem(const std::string& clip);

// given: the layout the user named (empty: none); clip: the clip's input path (empty: a live
// stream); builtin_rig: the run uses the built-in simulated rig; builtin_layout: that rig's layout
// file. `exists` tells whether a file exists (default: it can be opened for reading).
LayoutChoice chooseLayoutSource(const std::string& given, const std::string& clip, bool builtin_rig,
                                const std::string& builtin_layout, const std::function<bool(const std::string&)>& exists = {});

}  // namespace core
}  // namespace mirror_mocap
