// Runs a built tool as a user would (a shell command line, no standard input) and keeps its exit
// status and output, for the tests of the tools' command lines and of their behaviour on faults.
#pragma once

#include <gtest/gtest.h>

#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>

namespace tool_test {

struct Outcome {
  int status = -1;  // the exit status; -1 when the tool did not exit (killed by a signal)
  int signal = 0;   // the signal that ended it, if one did
  std::string out, err;
};

inline std::string slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// The tools are built beside the test binary (devel/lib/mirror_mocap).
inline std::string toolPath(const std::string& tool) {
  char buffer[4096];
  const ssize_t n = readlink("/proc/self/exe", buffer, sizeof(buffer) - 1);
  const std::string self(buffer, n > 0 ? static_cast<std::size_t>(n) : 0);
  return self.substr(0, self.rfind('/') + 1) + tool;
}

inline Outcome runTool(const std::string& tool, const std::string& args) {
  const std::string base = ::testing::TempDir() + "/mirror_mocap_cli_" + std::to_string(getpid());
  // exec: the shell's status is the tool's own (a tool killed by a signal shows as that signal).
  const int status =
      std::system(("exec " + toolPath(tool) + " " + args + " > " + base + ".out 2> " + base + ".err < /dev/null").c_str());
  Outcome o;
  o.status = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  o.signal = WIFSIGNALED(status) ? WTERMSIG(status) : 0;
  if (o.status > 128) o.signal = o.status - 128;  // a shell that reported the signal as 128 + N
  o.out = slurp(base + ".out");
  o.err = slurp(base + ".err");
  std::remove((base + ".out").c_str());
  std::remove((base + ".err").c_str());
  return o;
}

}  // namespace tool_test
