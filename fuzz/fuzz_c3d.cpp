// libFuzzer target: random bytes into c3d::readFromBuffer. c3d::Error (a documented rejection) is
// fine; anything else (another exception, a crash, a sanitizer report, an allocation beyond
// libFuzzer's limit) is a finding. A file that reads is written back (the writer must accept or
// reject with c3d::Error what the reader produced), and what the writer wrote must read back with
// the same first frame, frame count and points.
#include <cstdint>
#include <string>
#include <vector>

#include "mirror_mocap/core/c3d.h"

using namespace mirror_mocap::core;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::vector<std::uint8_t> bytes(data, data + size);
  c3d::File file;
  try {
    file = c3d::readFromBuffer(bytes, "fuzz");
  } catch (const c3d::Error&) {
    return 0;
  }
  try {
    const std::vector<std::uint8_t> again = c3d::writeToBuffer(file);
    if (again.size() < 512) __builtin_trap();                        // at least the header block
    const c3d::File back = c3d::readFromBuffer(again, "rewritten");  // c3d::Error here is a finding too
    if (back.first_frame != file.first_frame || back.frameCount() != file.frameCount() || back.pointCount() != file.pointCount())
      __builtin_trap();
  } catch (const c3d::Error& e) {
    // e.g. labels the writer cannot store; documented. The reader rejecting the writer's output is not.
    if (std::string(e.what()).find("'rewritten'") != std::string::npos) __builtin_trap();
  }
  return 0;
}
