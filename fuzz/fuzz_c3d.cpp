// libFuzzer target: random bytes into c3d::readFromBuffer. c3d::Error (a documented rejection) is
// fine; anything else (another exception, a crash, a sanitizer report, an allocation beyond
// libFuzzer's limit) is a finding. A file that reads is written back (the writer must accept or
// reject with c3d::Error what the reader produced). Reading the written file back is not checked
// yet: a file whose TRIAL:ACTUAL_START_FIELD holds a frame number above 65535 is written in a
// form the reader rejects as truncated (a known writer issue, see the README's fuzzing section).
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
  try {
    const std::vector<std::uint8_t> again = c3d::writeToBuffer(file);
    if (again.size() < 512) __builtin_trap();  // at least the header block
  } catch (const c3d::Error&) {
    // e.g. labels the writer cannot store; documented
  }
  return 0;
}
