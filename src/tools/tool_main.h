// The tools' exit codes and the one place where a tool's errors become them, so that no exception
// leaves main (an uncaught one aborts the program with status 134 and half a message):
//   0  done
//   1  an error: a file that cannot be read or written (named, with the reason), inconsistent input
//   2  a command line the tool cannot run with (command_line.h), or an output that is also an
//      input or another output (core::OutputClash)
//   3  the run finished but produced no usable result (the tool prints the counts that say why)
#pragma once

#include <exception>
#include <functional>
#include <iostream>
#include <new>
#include <string>

#include "mirror_mocap/core/output_files.h"
#include "command_line.h"

namespace mirror_mocap {
namespace tools {

constexpr int kErrorExitCode = 1;
constexpr int kNoResultExitCode = 3;

// Runs a tool's work and returns its exit code; an error is one line "TOOL: error: MESSAGE" on
// stderr (after a line break when fresh_line, to end a progress line).
inline int runReportingErrors(const std::string& tool, const std::function<int()>& work, bool fresh_line = false) {
  const char* const start = fresh_line ? "\n" : "";
  try {
    return work();
  } catch (const UsageError& e) {
    std::cerr << start;
    return reportUsageError(std::cerr, tool, e.what());
  } catch (const core::OutputClash& e) {
    std::cerr << start;
    return reportUsageError(std::cerr, tool, e.what());
  } catch (const std::bad_alloc&) {
    std::cerr << start << tool << ": error: out of memory\n";
  } catch (const std::exception& e) {
    std::cerr << start << tool << ": error: " << e.what() << "\n";
  } catch (...) {
    std::cerr << start << tool << ": error: an unknown exception\n";
  }
  return kErrorExitCode;
}

}  // namespace tools
}  // namespace mirror_mocap
