// The entry point of the library mirror_mocap_video, found by name when core::openFrameSource
// opens it (core/frame_source.h).
#pragma once

#include <string>
#include <vector>

#include "mirror_mocap/core/frame_source.h"

namespace mirror_mocap {
namespace video {

// A new source for the inputs (the caller owns it); throws like core::openFrameSource.
using OpenFunction = core::FrameSource* (*)(const std::vector<std::string>& inputs, const core::FrameSourceOptions& options);

constexpr const char* kOpenSymbol = "mirror_mocap_open_frame_source";

}  // namespace video
}  // namespace mirror_mocap
