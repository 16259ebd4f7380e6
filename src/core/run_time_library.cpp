#include "mirror_mocap/core/run_time_library.h"

#include <dlfcn.h>

#include <map>
#include <mutex>
#include <stdexcept>

namespace mirror_mocap {
namespace core {

std::string coreLibraryDirectory() {
  // dladdr names the object holding an address, here one of this library's own variables.
  static const char anchor = 0;
  Dl_info info{};
  if (dladdr(&anchor, &info) == 0 || info.dli_fname == nullptr) return "";
  const std::string library = info.dli_fname;
  const std::string::size_type slash = library.find_last_of('/');
  return slash == std::string::npos ? "." : library.substr(0, slash);
}

void* runTimeLibrarySymbol(const std::string& library, const std::string& symbol, const std::string& what) {
  static std::mutex mutex;
  static std::map<std::string, void*> opened;  // never closed: their objects may outlive any caller
  std::lock_guard<std::mutex> lock(mutex);
  // Beside the core library; where the loader does not say where that is, on its search path.
  const std::string dir = coreLibraryDirectory();
  const std::string path = (dir.empty() ? "" : dir + "/") + "lib" + library + ".so";
  void*& handle = opened[path];
  if (handle == nullptr) {
    handle = dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);
    if (handle == nullptr) {
      const char* reason = dlerror();
      throw std::runtime_error(what + " needs the library " + path + ", which cannot be loaded: " +
                               (reason ? reason : "unknown reason") + " (is the package installed whole?)");
    }
  }
  dlerror();
  void* address = dlsym(handle, symbol.c_str());
  if (address == nullptr) {
    const char* reason = dlerror();
    throw std::runtime_error(what + " needs " + symbol + " in " + path +
                             ", which it lacks: " + (reason ? reason : "no such symbol"));
  }
  return address;
}

}  // namespace core
}  // namespace mirror_mocap
