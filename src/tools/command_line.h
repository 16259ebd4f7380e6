// The tools' command lines, read with Boost.Program_options: --help generated from the option
// table, values parsed strictly (boost::lexical_cast rejects "12abc") and checked against ranges,
// and one way to report a usage error (a line naming the option, a hint to --help, exit status 2).
#pragma once

#include <boost/lexical_cast.hpp>
#include <boost/program_options.hpp>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <functional>
#include <iostream>
#include <limits>
#include <ostream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

namespace mirror_mocap {
namespace tools {

namespace po = boost::program_options;

// The exit status of every tool for a command line it cannot run with.
constexpr int kUsageExitCode = 2;

// A command line the tool cannot run with; the message names the option.
class UsageError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// A number as the help text and error messages show it (6 significant digits, no trailing zeros).
template <typename T>
std::string text(T value) {
  std::ostringstream out;
  out << value;
  return out.str();
}

// A value that must pass a check once parsed; otherwise program_options' error naming the option,
// "option '--x' needs REQUIREMENT, got 'VALUE'".
template <typename T>
class CheckedValue : public po::typed_value<T> {
 public:
  CheckedValue(T* store, std::function<bool(const T&)> check, std::string requirement)
      : po::typed_value<T>(store), check_(std::move(check)), requirement_(std::move(requirement)) {}

  void xparse(boost::any& value_store, const std::vector<std::string>& tokens) const override {
    po::typed_value<T>::xparse(value_store, tokens);
    if (!check_(boost::any_cast<const T&>(value_store))) {
      po::error_with_option_name error("option '%canonical_option%' needs " + requirement_ + ", got '%value%'");
      std::string given;
      for (const std::string& token : tokens) given += (given.empty() ? "" : " ") + token;
      error.set_substitute("value", given);
      throw error;
    }
  }

 private:
  std::function<bool(const T&)> check_;
  std::string requirement_;
};

// A value of exactly `count` tokens after the option (--known I J METRES); with composing(), the
// option may be repeated and the tokens of every occurrence are appended. (The tokens are taken
// as a multi-token value, up to the next option, and counted here: program_options would take a
// fixed count of tokens even when one of them is the next option.)
template <typename T>
class TupleValue : public po::typed_value<std::vector<T>> {
 public:
  TupleValue(std::vector<T>* store, unsigned count) : po::typed_value<std::vector<T>>(store), count_(count) {}
  unsigned min_tokens() const override { return 1; }
  unsigned max_tokens() const override { return count_; }

  void xparse(boost::any& value_store, const std::vector<std::string>& tokens) const override {
    if (tokens.size() != count_) {
      po::error_with_option_name error("option '%canonical_option%' needs " + std::to_string(count_) + " values, got '%value%'");
      std::string given;
      for (const std::string& token : tokens) given += (given.empty() ? "" : " ") + token;
      error.set_substitute("value", given);
      throw error;
    }
    po::typed_value<std::vector<T>>::xparse(value_store, tokens);
  }

 private:
  unsigned count_;
};

// What inRange() asks for, for the error message and the help text.
template <typename T>
std::string rangeRequirement(T lo, T hi) {
  return (std::is_integral<T>::value ? "a whole number in " : "a number in ") + text(lo) + ".." + text(hi);
}

// One number of a multi-token value (--known I J METRES), parsed as strictly as a single value
// and passing `check`; otherwise UsageError naming the option.
template <typename T>
T number(const std::string& option, const std::string& token, const std::function<bool(const T&)>& check,
         const std::string& requirement) {
  T value{};
  if (!boost::conversion::try_lexical_convert(token, value) || !check(value)) {
    throw UsageError("option '" + option + "' needs " + requirement + ", got '" + token + "'");
  }
  return value;
}

template <typename T>
T number(const std::string& option, const std::string& token, T lo, T hi) {
  return number<T>(
      option, token, [lo, hi](const T& v) { return v >= lo && v <= hi; }, rangeRequirement(lo, hi));
}

template <typename T>
po::typed_value<T>* checked(T* store, std::function<bool(const T&)> check, const std::string& requirement) {
  return new CheckedValue<T>(store, std::move(check), requirement);
}

// A number in lo..hi (both included); floating-point numbers also finite.
template <typename T>
po::typed_value<T>* inRange(T* store, T lo, T hi) {
  return checked<T>(
      store, [lo, hi](const T& v) { return v >= lo && v <= hi; }, rangeRequirement(lo, hi));
}

// A number >= lo; floating-point numbers also finite.
template <typename T>
po::typed_value<T>* atLeast(T* store, T lo) {
  const std::string what = std::is_integral<T>::value ? "a whole number >= " : "a finite number >= ";
  return checked<T>(
      store, [lo](const T& v) { return v >= lo && v <= std::numeric_limits<T>::max(); }, what + text(lo));
}

// A finite floating-point number (lexical_cast reads "nan" and "inf" too).
inline po::typed_value<double>* finite(double* store) {
  return checked<double>(
      store, [](const double& v) { return std::isfinite(v); }, "a finite number");
}

// A stamp a bag can hold, seconds: above 0 (a zero stamp means "no time" to ROS, and rosbag
// refuses it) and at most 4e9 (ros::Time counts 32-bit seconds).
inline po::typed_value<double>* bagStamp(double* store) {
  return checked<double>(
      store, [](const double& v) { return std::isfinite(v) && v > 0.0 && v <= 4e9; },
      "a stamp in seconds above 0 and at most 4e9 (0 means 'no time' to ROS)");
}

// One word of a fixed list.
inline po::typed_value<std::string>* oneOf(std::string* store, const std::vector<std::string>& choices) {
  std::string list;
  for (std::size_t k = 0; k < choices.size(); ++k) {
    list += (k == 0 ? "" : ", ") + choices[k];
  }
  return checked<std::string>(
      store,
      [choices](const std::string& v) {
        for (const std::string& c : choices) {
          if (v == c) return true;
        }
        return false;
      },
      "one of " + list);
}

template <typename T>
po::typed_value<std::vector<T>>* tuple(std::vector<T>* store, unsigned count) {
  return new TupleValue<T>(store, count);
}

// A group of options as --help shows them: 100 columns, the descriptions from column 50 at most.
inline po::options_description optionGroup(const std::string& caption) {
  constexpr unsigned kLineLength = 100;
  return po::options_description(caption, kLineLength, kLineLength / 2);
}

// `value` with the variable's present value as its default, shown as text() writes it (0.0035,
// where lexical_cast would write 0.0035000000000000001).
template <typename T>
po::typed_value<T>* withDefault(po::typed_value<T>* value, const T& present) {
  return value->default_value(present, text(present));
}

// Adds --help / -h to a tool's options.
inline void addHelpOption(po::options_description& options) { options.add_options()("help,h", "print this help and exit"); }

// A parsed command line. When --help was given the values are not checked for required options
// nor stored into the program's variables.
struct CommandLine {
  po::variables_map values;
  bool help = false;
  // Given on the command line (not a default).
  bool given(const std::string& name) const { return values.count(name) > 0 && !values[name].defaulted(); }
};

// The arguments after the program name (and after a mode word: first = 2).
inline std::vector<std::string> arguments(int argc, const char* const* argv, int first = 1) {
  std::vector<std::string> args;
  for (int i = first; i < argc; ++i) args.emplace_back(argv[i]);
  return args;
}

// Parses `args` against `options` (shown by --help) and `hidden` (not shown: the storage of the
// positional arguments), then stores the values into the program's variables. Options are spelled
// out in full (no abbreviations). Throws UsageError with program_options' message, which names the
// option (unknown, missing, given twice, a value that does not parse or is out of range).
inline CommandLine parseCommandLine(const std::vector<std::string>& args, const po::options_description& options,
                                    const po::positional_options_description& positional = {},
                                    const po::options_description& hidden = po::options_description()) {
  // Arguments beyond the positional ones the tool takes are collected, so that the error names them.
  const char* const kExtra = "unexpected-argument";
  po::options_description all;
  all.add(options).add(hidden);
  all.add_options()(kExtra, po::value<std::vector<std::string>>(), "");
  po::positional_options_description with_extra = positional;
  if (positional.max_total_count() != std::numeric_limits<unsigned>::max()) with_extra.add(kExtra, -1);
  CommandLine line;
  try {
    const int style = po::command_line_style::default_style & ~po::command_line_style::allow_guessing;
    po::store(po::command_line_parser(args).options(all).positional(with_extra).style(style).run(), line.values);
    line.help = line.values.count("help") > 0;
    if (!line.help) po::notify(line.values);
  } catch (const po::error& e) {
    throw UsageError(e.what());
  }
  if (!line.help && line.values.count(kExtra)) {
    throw UsageError("unexpected argument '" + line.values[kExtra].as<std::vector<std::string>>().front() + "'");
  }
  return line;
}

// The --help text: usage and description, the option table as program_options lays it out
// (name, value, default, description), and closing notes.
inline std::string helpText(const std::string& head, const po::options_description& options, const std::string& tail = "") {
  std::ostringstream out;
  out << head;
  if (!head.empty() && head.back() != '\n') out << '\n';
  std::ostringstream table;
  table << options;
  const std::string text = table.str();
  out << '\n' << text.substr(std::min(text.find_first_not_of('\n'), text.size()));
  if (!tail.empty()) out << '\n' << tail << (tail.back() == '\n' ? "" : "\n");
  return out.str();
}

// The command line of a tool that reads a clip (one bag, one video, or image files / a folder /
// a glob): the positional arguments are the clip's inputs, stored into `inputs` and left out of
// the option table. --help prints helpText(head, options, tail) on stdout and exits with status 0;
// no input at all is a UsageError.
inline CommandLine parseClipCommandLine(int argc, const char* const* argv, const po::options_description& options,
                                        std::vector<std::string>* inputs, const std::string& head, const std::string& tail) {
  po::options_description hidden;
  hidden.add_options()("clip", po::value(inputs), "one bag, one video, or image files / a folder / a glob");
  po::positional_options_description positional;
  positional.add("clip", -1);
  CommandLine line = parseCommandLine(arguments(argc, argv), options, positional, hidden);
  if (line.help) {
    std::cout << helpText(head, options, tail);
    std::exit(0);
  }
  if (inputs->empty()) throw UsageError("no input clip given");
  return line;
}

// Reports a usage error: "TOOL: error: MESSAGE" and "(see TOOL --help)". Returns kUsageExitCode.
inline int reportUsageError(std::ostream& err, const std::string& tool, const std::string& message) {
  err << tool << ": error: " << message << "\n(see " << tool << " --help)\n";
  return kUsageExitCode;
}

}  // namespace tools
}  // namespace mirror_mocap
