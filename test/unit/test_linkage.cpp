// The libraries' direct dependencies, read from the shared objects the tests run against: the core
// and the simulator must not need OpenCV's videoio or FFmpeg, which bring FFmpeg, GStreamer and their
// codec libraries into every nodelet and benchmark (and libhwy, whose start-up code valgrind cannot run
// on a CPU without RDTSCP), nor its imgcodecs (GDAL, OpenEXR, ...). Only the footage library reads
// videos; it and the image codecs library are opened at run time when needed. The offline code
// (C3D, evaluation, mirror calibration) is a library of its own, which no library the nodelets load
// needs.
#include <dlfcn.h>
#include <elf.h>
#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <stdexcept>
#include <string>
#include <vector>

#include "mirror_mocap/core/c3d.h"
#include "mirror_mocap/core/evaluation.h"
#include "mirror_mocap/core/mirror_calibration.h"
#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/core/run_time_library.h"
#include "mirror_mocap/sim/face_model.h"
#include "mirror_mocap/video/frame_source.h"

namespace {

// The file of the shared object that holds `symbol`.
std::string objectPath(const void* symbol) {
  Dl_info info{};
  if (dladdr(symbol, &info) == 0 || info.dli_fname == nullptr) return {};
  return info.dli_fname;
}

// DT_NEEDED entries of a 64-bit little-endian ELF file, from its section headers (.dynamic and the
// string table it links to). Empty when the file cannot be read or parsed.
std::vector<std::string> neededLibraries(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  const std::vector<char> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (bytes.size() < sizeof(Elf64_Ehdr) || std::memcmp(bytes.data(), ELFMAG, SELFMAG) != 0 || bytes[EI_CLASS] != ELFCLASS64) {
    return {};
  }
  Elf64_Ehdr header;
  std::memcpy(&header, bytes.data(), sizeof header);
  const auto section = [&](std::size_t index, Elf64_Shdr& out) {
    const std::size_t offset = header.e_shoff + index * sizeof(Elf64_Shdr);
    if (index >= header.e_shnum || offset + sizeof(Elf64_Shdr) > bytes.size()) return false;
    std::memcpy(&out, bytes.data() + offset, sizeof out);
    return out.sh_offset + out.sh_size <= bytes.size();
  };
  std::vector<std::string> needed;
  for (std::size_t i = 0; i < header.e_shnum; ++i) {
    Elf64_Shdr dynamic, strings;
    if (!section(i, dynamic) || dynamic.sh_type != SHT_DYNAMIC || !section(dynamic.sh_link, strings)) continue;
    for (std::size_t k = 0; (k + 1) * sizeof(Elf64_Dyn) <= dynamic.sh_size; ++k) {
      Elf64_Dyn entry;
      std::memcpy(&entry, bytes.data() + dynamic.sh_offset + k * sizeof(Elf64_Dyn), sizeof entry);
      if (entry.d_tag == DT_NULL) break;
      if (entry.d_tag != DT_NEEDED || entry.d_un.d_val >= strings.sh_size) continue;
      const char* name = bytes.data() + strings.sh_offset + entry.d_un.d_val;
      needed.emplace_back(name, strnlen(name, strings.sh_size - entry.d_un.d_val));
    }
  }
  return needed;
}

// The footage library, opened as core::openFrameSource opens it.
std::string videoLibraryPath() {
  return objectPath(mirror_mocap::core::runTimeLibrarySymbol("mirror_mocap_video", "mirror_mocap_open_frame_source", "the test"));
}

// OpenCV's videoio or FFmpeg's decoders (which the footage library uses itself).
bool needsVideoio(const std::vector<std::string>& needed) {
  for (const std::string& name : needed) {
    if (name.find("opencv_videoio") != std::string::npos || name.rfind("libavcodec", 0) == 0 || name.rfind("libavformat", 0) == 0)
      return true;
  }
  return false;
}

// OpenCV's image codecs, directly or through cv_bridge.
bool needsImgcodecs(const std::vector<std::string>& needed) {
  for (const std::string& name : needed) {
    if (name.find("opencv_imgcodecs") != std::string::npos || name.find("cv_bridge") != std::string::npos) return true;
  }
  return false;
}

TEST(Linkage, OnlyTheFootageLibraryNeedsOpenCvVideoio) {
  const std::string core = objectPath(reinterpret_cast<const void*>(&mirror_mocap::core::loadRig));
  const std::string sim = objectPath(reinterpret_cast<const void*>(&mirror_mocap::sim::loadObj));
  const std::string video = videoLibraryPath();
  ASSERT_NE(core.find("libmirror_mocap_core"), std::string::npos) << core;
  ASSERT_NE(sim.find("libmirror_mocap_sim"), std::string::npos) << sim;
  ASSERT_NE(video.find("libmirror_mocap_video"), std::string::npos) << video;

  const std::vector<std::string> core_needed = neededLibraries(core);
  const std::vector<std::string> video_needed = neededLibraries(video);
  // The reader finds what is there: the core needs OpenCV's core module, the footage library
  // FFmpeg's decoders.
  bool core_needs_opencv_core = false, video_needs_libavcodec = false;
  for (const std::string& name : core_needed) core_needs_opencv_core |= name.rfind("libopencv_core.so", 0) == 0;
  for (const std::string& name : video_needed) video_needs_libavcodec |= name.rfind("libavcodec.so", 0) == 0;
  EXPECT_TRUE(core_needs_opencv_core) << core;
  EXPECT_TRUE(video_needs_libavcodec) << video;
  EXPECT_TRUE(needsVideoio(video_needed)) << video;

  EXPECT_FALSE(needsVideoio(core_needed)) << core << " needs opencv_videoio";
  EXPECT_FALSE(needsVideoio(neededLibraries(sim))) << sim << " needs opencv_videoio";
  // The core's SIMD pass uses Highway's headers only: libhwy's start-up code would stop valgrind.
  for (const std::string& name : core_needed) EXPECT_EQ(name.find("libhwy"), std::string::npos) << core << " needs " << name;
}

TEST(Linkage, OnlyTheCodecLibrariesNeedOpenCvImgcodecs) {
  const std::string core = objectPath(reinterpret_cast<const void*>(&mirror_mocap::core::loadRig));
  const std::string video = videoLibraryPath();
  ASSERT_NE(video.find("libmirror_mocap_video"), std::string::npos) << video;
  EXPECT_TRUE(needsImgcodecs(neededLibraries(video))) << video;  // the reader finds what is there
  const std::filesystem::path dir = std::filesystem::path(core).parent_path();
  const std::filesystem::path codecs = dir / "libmirror_mocap_image_codecs.so";
  ASSERT_TRUE(std::filesystem::exists(codecs)) << codecs;
  EXPECT_TRUE(needsImgcodecs(neededLibraries(codecs.string()))) << codecs;
  // The libraries `process` loads for a bag (the ROS one only in a catkin build), and the program itself.
  std::vector<std::filesystem::path> bag_only = {core, dir / "libmirror_mocap_sim.so", dir / "libmirror_mocap_offline.so",
                                                 dir / "libmirror_mocap_ros.so", dir / "mirror_mocap" / "process"};
  for (const std::filesystem::path& path : bag_only) {
    if (!std::filesystem::exists(path)) continue;
    const std::vector<std::string> needed = neededLibraries(path.string());
    EXPECT_FALSE(needed.empty()) << path << ": no dependencies read";
    EXPECT_FALSE(needsImgcodecs(needed)) << path << " needs OpenCV's image codecs";
    EXPECT_FALSE(needsVideoio(needed)) << path << " needs OpenCV's videoio";
    for (const std::string& name : needed) EXPECT_EQ(name.find("mirror_mocap_video"), std::string::npos) << path;
  }
}

bool needsOffline(const std::vector<std::string>& needed) {
  for (const std::string& name : needed) {
    if (name.find("mirror_mocap_offline") != std::string::npos) return true;
  }
  return false;
}

TEST(Linkage, NoLibraryOfTheNodeletsNeedsTheOfflineLibrary) {
  const std::string offline[] = {objectPath(reinterpret_cast<const void*>(&mirror_mocap::core::c3d::readFromBuffer)),
                                 objectPath(reinterpret_cast<const void*>(&mirror_mocap::core::evaluation::evaluate)),
                                 objectPath(reinterpret_cast<const void*>(&mirror_mocap::core::calibrateMirrorFromBoard))};
  for (const std::string& path : offline) EXPECT_NE(path.find("libmirror_mocap_offline"), std::string::npos) << path;
  const std::string core = objectPath(reinterpret_cast<const void*>(&mirror_mocap::core::loadRig));
  const std::string sim = objectPath(reinterpret_cast<const void*>(&mirror_mocap::sim::loadObj));
  EXPECT_FALSE(needsOffline(neededLibraries(core))) << core;
  EXPECT_FALSE(needsOffline(neededLibraries(sim))) << sim;
  // The ROS libraries lie beside the core in a catkin build (none in a core-only build).
  const std::filesystem::path dir = std::filesystem::path(core).parent_path();
  for (const char* name : {"libmirror_mocap_ros.so", "libmirror_mocap_nodelets.so"}) {
    const std::filesystem::path path = dir / name;
    if (!std::filesystem::exists(path)) continue;
    const std::vector<std::string> needed = neededLibraries(path.string());
    EXPECT_FALSE(needed.empty()) << path << ": no dependencies read";
    EXPECT_FALSE(needsOffline(needed)) << path << " needs the offline library";
  }
}

// The message of the std::runtime_error that opening `symbol` of `library` throws ("" if none).
std::string runTimeLibraryError(const std::string& library, const std::string& symbol, const std::string& what) {
  try {
    mirror_mocap::core::runTimeLibrarySymbol(library, symbol, what);
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "";
}

TEST(RunTimeLibrary, AMissingLibraryOrSymbolIsAnErrorSayingWhatNeedsIt) {
  const std::string no_library = runTimeLibraryError("mirror_mocap_no_such_library", "anything", "reading the test's footage");
  EXPECT_NE(no_library.find("reading the test's footage needs the library"), std::string::npos) << no_library;
  EXPECT_NE(no_library.find("libmirror_mocap_no_such_library.so"), std::string::npos) << no_library;
  const std::string no_symbol = runTimeLibraryError("mirror_mocap_image_codecs", "no_such_symbol", "encoding the test's image");
  EXPECT_NE(no_symbol.find("encoding the test's image needs no_such_symbol"), std::string::npos) << no_symbol;
  // The same library and symbol twice: the same address (opened once).
  using mirror_mocap::core::runTimeLibrarySymbol;
  EXPECT_EQ(runTimeLibrarySymbol("mirror_mocap_video", "mirror_mocap_open_frame_source", "a"),
            runTimeLibrarySymbol("mirror_mocap_video", "mirror_mocap_open_frame_source", "b"));
}

}  // namespace
