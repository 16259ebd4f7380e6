// The package's libraries that are opened only when a run needs them (video decoding, image file
// codecs): each brings a large tree of shared libraries (FFmpeg, GStreamer, GDAL, ...) whose
// loading and initialisers would otherwise cost every program at start-up. They lie beside the
// core library (the build's devel space, or the installed package's lib folder).
#pragma once

#include <string>

namespace mirror_mocap {
namespace core {

// The address of `symbol` in the package's library `library` (the target name, e.g.
// "mirror_mocap_video" for libmirror_mocap_video.so beside the core library), opened on first use
// and kept open. std::runtime_error saying that `what` needs it when it cannot be opened or lacks
// the symbol.
void* runTimeLibrarySymbol(const std::string& library, const std::string& symbol, const std::string& what);

// The folder of the core library itself ("" when the loader does not say).
std::string coreLibraryDirectory();

}  // namespace core
}  // namespace mirror_mocap
