// libFuzzer target: random bytes into c3d::readFromBuffer. c3d::Error (a documented rejection) is
// fine; anything else (another exception, a crash, a sanitizer report, an allocation beyond
// libFuzzer's limit) is a finding. A file that reads is written back and read again: the writer
// must accept what the reader produced and keep its shape.
#include <cstdint>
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
  std::vector<std::uint8_t> again;
  try {
    again = c3d::writeToBuffer(file);
  } catch (const c3d::Error&) {
    return 0;  // e.g. labels the writer cannot store; documented
  }
  const c3d::File back = c3d::readFromBuffer(again, "fuzz round trip");
  if (back.frameCount() != file.frameCount() || back.pointCount() != file.pointCount()) __builtin_trap();
  return 0;
}
