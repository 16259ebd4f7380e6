// Reading and writing the package's YAML files (rig, colour classes, marker layouts, the face
// model's landmark table) with yaml-cpp, so that they are plain YAML that other readers
// (Python's yaml.safe_load, rosparam) read to the same values.
//
// Reading is strict where YAML readers differ: numbers must be plain decimal numbers in a form
// that YAML 1.1 and 1.2 readers both take for numbers (12, -0.5, 1.5e-3; not 1e5, which YAML 1.1
// reads as a string, nor 010, which it reads as octal), strings and map keys that a YAML 1.1 reader
// would take for a number, a boolean or null must be quoted, keys are unique, a file is one document.
// Errors name the file, the key and, where the text has one, the line and column (1-based).
//
// Files in OpenCV's YAML dialect (a '%YAML:1.0' first line; 'key:value' without a space inside
// flow maps, which other readers take for one key "key:value") are still read, as OpenCV meant
// them, with a one-line warning on stderr (once per file) saying how to rewrite them.
#pragma once

#include <yaml-cpp/yaml.h>

#include <Eigen/Core>

#include <cstdint>
#include <set>
#include <string>
#include <vector>

namespace mirror_mocap {
namespace core {

// The text of an OpenCV-dialect file rewritten as standard YAML of the same meaning.
struct NormalisedYamlText {
  std::string text;
  bool opencv_directive = false;  // a '%YAML:1.0' first line was blanked (line numbers are kept)
  int flow_key_spaces = 0;        // spaces inserted after 'key:' inside flow maps
  // Per inserted space: its 0-based line and the column of the space in `text`, to map error
  // columns back to the original text.
  std::vector<std::pair<int, int>> inserted_at;
  bool changed() const { return opencv_directive || flow_key_spaces > 0; }
};
NormalisedYamlText normaliseOpenCvYaml(const std::string& text);

// No OpenCV-dialect warning for this path (for the tool that rewrites such files).
void suppressOpenCvDialectWarning(const std::string& path);

// Whether a plain (unquoted) scalar with this text is read by some YAML reader as something other
// than a string: null, a boolean, a number, a date, a merge key (YAML 1.1's forms included).
bool plainScalarMayNotBeString(const std::string& text);

// One YAML file being read: its parsed top-level map and strict accessors whose errors read
// "<kind> 'PATH': KEY: WHY (line L, column C)", e.g. kind "rig file".
class YamlFileReader {
 public:
  // Reads and parses the file (std::runtime_error naming it on any problem); the top level must
  // be a map.
  YamlFileReader(const std::string& kind, const std::string& path);

  const std::string& path() const { return path_; }
  const YAML::Node& root() const { return root_; }
  // True when the file was in OpenCV's dialect (and a warning was printed for it).
  bool wasOpenCvDialect() const { return opencv_dialect_; }

  [[noreturn]] void fail(const std::string& key, const std::string& why) const;
  // Like fail, with the node's line and column when it has them.
  [[noreturn]] void fail(const YAML::Node& node, const std::string& key, const std::string& why) const;

  // A key present with a non-null value.
  static bool has(const YAML::Node& map, const std::string& name);
  // Fails unless `node` is a map whose keys are all in `allowed` ("where.key: unknown key").
  void onlyKeys(const YAML::Node& node, const std::string& where, const std::set<std::string>& allowed) const;

  // A finite number (an integer is a number too).
  double number(const YAML::Node& node, const std::string& key) const;
  // A finite number in [min, max]; otherwise "KEY: VALUE is out of range (MIN..MAX)".
  double number(const YAML::Node& node, const std::string& key, double min, double max) const;
  // A decimal integer in [min, max]; otherwise "KEY: not an integer in MIN..MAX ('VALUE')".
  std::int64_t integer(const YAML::Node& node, const std::string& key, std::int64_t min, std::int64_t max) const;
  // true or false (YAML 1.2's booleans: true, True, TRUE, false, False, FALSE). YAML 1.1's other
  // words (yes, no, on, off, y, n), which YAML 1.2 readers take for strings, are refused.
  bool boolean(const YAML::Node& node, const std::string& key) const;
  // A string (plain scalars that other readers would not take for strings are refused).
  std::string string(const YAML::Node& node, const std::string& key) const;
  // A sequence (n > 0: of exactly n elements).
  void sequence(const YAML::Node& node, const std::string& key, std::size_t n = 0) const;
  std::vector<double> numbers(const YAML::Node& node, const std::string& key, std::size_t n) const;
  std::vector<double> numbers(const YAML::Node& node, const std::string& key, std::size_t n, double min, double max) const;
  Eigen::Vector3d vec3(const YAML::Node& node, const std::string& key) const;
  Eigen::Vector3d vec3(const YAML::Node& node, const std::string& key, double min, double max) const;

 private:
  std::string where(const YAML::Node& node) const;  // " (line L, column C)" or ""

  std::string kind_, path_;
  YAML::Node root_;
  bool opencv_dialect_ = false;
  std::vector<std::pair<int, int>> inserted_at_;
};

// Formats a double so that it reads back to the same value in C++ and in Python (shortest
// round-trip digits, always with a decimal point: 0.1, 560.0, 1.0e-05).
std::string yamlDouble(double v);

// Emitter helpers: a string quoted when a plain scalar would not read as that string; a flow
// sequence of doubles.
void emitString(YAML::Emitter& out, const std::string& s);
void emitDoubles(YAML::Emitter& out, const std::vector<double>& values);

// Writes the emitter's document to `path` (through a temporary file renamed over it, so that a
// reader never sees half a file, core/output_files.h); throws WriteError "cannot write <kind>
// 'PATH': REASON" on any failure.
void writeYamlFile(const YAML::Emitter& out, const std::string& path, const std::string& kind);

}  // namespace core
}  // namespace mirror_mocap
