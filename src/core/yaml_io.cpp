#include "mirror_mocap/core/yaml_io.h"

#include "mirror_mocap/core/output_files.h"

#include <unistd.h>

#include <yaml-cpp/eventhandler.h>

#include <charconv>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <iterator>
#include <limits>
#include <mutex>
#include <sstream>
#include <stdexcept>

namespace mirror_mocap {
namespace core {

NormalisedYamlText normaliseOpenCvYaml(const std::string& in) {
  NormalisedYamlText r;
  std::string text = in;
  // OpenCV writes (and requires) '%YAML:1.0', which is not a YAML directive; the line is blanked
  // so that line numbers stay those of the file.
  if (text.compare(0, 6, "%YAML:") == 0) {
    text.erase(0, std::min(text.find('\n'), text.size()));
    r.opencv_directive = true;
  }
  r.text.reserve(text.size() + 64);
  std::vector<char> flow;   // open flow collections, innermost last
  bool expect_key = false;  // inside a flow map, before the current entry's ':'
  char quote = 0;           // the open quote, while in a quoted scalar
  bool comment = false;
  char last = '\n';  // the last character other than a space or tab
  int line = 0;
  for (std::size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    const char next = i + 1 < text.size() ? text[i + 1] : '\n';
    if (c == '\n') {
      r.text += c;
      ++line;
      comment = false;
      last = '\n';
      continue;
    }
    const char prev = r.text.empty() ? '\n' : r.text.back();
    if (comment) {
      r.text += c;
      continue;
    }
    if (quote) {
      r.text += c;
      if (quote == '"' && c == '\\' && next != '\n') {
        r.text += next;
        ++i;
      } else if (c == quote) {
        if (quote == '\'' && next == '\'') {
          r.text += next;
          ++i;
        } else {
          quote = 0;
        }
      }
      last = c;
      continue;
    }
    const bool at_token_start = std::string(" \t\n[{,:-?").find(prev) != std::string::npos;
    if (c == '#' && (prev == ' ' || prev == '\t' || prev == '\n')) {
      comment = true;
    } else if ((c == '"' || c == '\'') && at_token_start) {
      quote = c;
    } else if ((c == '[' || c == '{') && (!flow.empty() || std::string("\n:-?[{,").find(last) != std::string::npos)) {
      flow.push_back(c);
      expect_key = c == '{';
    } else if ((c == ']' || c == '}') && !flow.empty()) {
      flow.pop_back();
      expect_key = false;
    } else if (c == ',' && !flow.empty() && flow.back() == '{') {
      expect_key = true;
    } else if (c == ':' && !flow.empty() && flow.back() == '{' && expect_key) {
      expect_key = false;
      r.text += c;
      last = c;
      if (std::string(" \t\r\n,}").find(next) == std::string::npos) {
        const std::size_t line_start = r.text.rfind('\n');
        const int column = static_cast<int>(line_start == std::string::npos ? r.text.size() : r.text.size() - line_start - 1);
        r.text += ' ';
        r.inserted_at.emplace_back(line, column);
        ++r.flow_key_spaces;
      }
      continue;
    }
    r.text += c;
    if (c != ' ' && c != '\t') last = c;
  }
  return r;
}

bool plainScalarMayNotBeString(const std::string& s) {
  if (s.empty()) return true;
  static const std::set<std::string> words = {"~",  "null", "Null", "NULL", "y",    "Y",    "yes",  "Yes",   "YES",   "n",
                                              "N",  "no",   "No",   "NO",   "true", "True", "TRUE", "false", "False", "FALSE",
                                              "on", "On",   "ON",   "off",  "Off",  "OFF",  "<<",   "="};
  if (words.count(s)) return true;
  const auto digit = [](char c) { return c >= '0' && c <= '9'; };
  const char c0 = s[0];
  const char c1 = s.size() > 1 ? s[1] : '\0';
  if (digit(c0)) return true;                                             // numbers, dates, 1:30
  if ((c0 == '+' || c0 == '-') && (digit(c1) || c1 == '.')) return true;  // signed numbers, -.inf
  if (c0 == '.' && s.size() > 1) return true;                             // .5, .inf, .nan
  return false;
}

namespace {

bool isDecimalInteger(const std::string& s) {
  std::size_t i = (!s.empty() && (s[0] == '+' || s[0] == '-')) ? 1 : 0;
  if (i >= s.size()) return false;
  if (s[i] == '0') return i + 1 == s.size();  // a leading zero is octal to YAML 1.1
  for (; i < s.size(); ++i)
    if (s[i] < '0' || s[i] > '9') return false;
  return true;
}

// [-+]?[0-9]+\.[0-9]*([eE][-+][0-9]+)? : a float to YAML 1.1 (which needs the point and the
// exponent's sign) and to YAML 1.2 alike.
bool isDecimalFloat(const std::string& s) {
  std::size_t i = (!s.empty() && (s[0] == '+' || s[0] == '-')) ? 1 : 0;
  const auto digits = [&] {
    const std::size_t from = i;
    while (i < s.size() && s[i] >= '0' && s[i] <= '9') ++i;
    return i - from;
  };
  if (digits() == 0 || i >= s.size() || s[i] != '.') return false;
  ++i;
  digits();
  if (i == s.size()) return true;
  if (s[i] != 'e' && s[i] != 'E') return false;
  ++i;
  if (i >= s.size() || (s[i] != '+' && s[i] != '-')) return false;
  ++i;
  return digits() > 0 && i == s.size();
}

bool isNonFiniteWord(const std::string& s) {
  static const std::set<std::string> words = {".inf",  ".Inf",  ".INF",  "+.inf", "+.Inf", "+.INF",
                                              "-.inf", "-.Inf", "-.INF", ".nan",  ".NaN",  ".NAN"};
  return words.count(s) > 0;
}

std::mutex warned_mutex;
std::set<std::string> warned_paths;  // the files warned about (once each)

void warnOnce(const std::string& path, const NormalisedYamlText& fixed) {
  const std::lock_guard<std::mutex> lock(warned_mutex);
  if (!warned_paths.insert(path).second) return;
  std::string what;
  if (fixed.opencv_directive) what = "a '%YAML:1.0' line";
  if (fixed.flow_key_spaces > 0) what += std::string(what.empty() ? "" : " and ") + "'key:value' without a space in flow maps";
  std::cerr << "mirror_mocap: warning: '" << path << "' is in OpenCV's YAML dialect (" << what
            << "), which other YAML readers read differently; rewrite it as standard YAML with: rosrun mirror_mocap "
               "convert_config "
            << path << " NEW" << std::endl;
}

// Parser events that only note where each document starts.
struct DocumentStarts : YAML::EventHandler {
  YAML::Mark last;
  void OnDocumentStart(const YAML::Mark& mark) override { last = mark; }
  void OnDocumentEnd() override {}
  void OnNull(const YAML::Mark&, YAML::anchor_t) override {}
  void OnAlias(const YAML::Mark&, YAML::anchor_t) override {}
  void OnScalar(const YAML::Mark&, const std::string&, YAML::anchor_t, const std::string&) override {}
  void OnSequenceStart(const YAML::Mark&, const std::string&, YAML::anchor_t, YAML::EmitterStyle::value) override {}
  void OnSequenceEnd() override {}
  void OnMapStart(const YAML::Mark&, const std::string&, YAML::anchor_t, YAML::EmitterStyle::value) override {}
  void OnMapEnd() override {}
};

constexpr long kMaxNodes = 1000000;  // aliases can make a small text a huge tree

}  // namespace

void suppressOpenCvDialectWarning(const std::string& path) {
  const std::lock_guard<std::mutex> lock(warned_mutex);
  warned_paths.insert(path);
}

YamlFileReader::YamlFileReader(const std::string& kind, const std::string& path) : kind_(kind), path_(path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) fail("file", "cannot be opened");
  std::string raw((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (in.bad()) fail("file", "cannot be read");
  // A UTF-8 byte order mark (editors on Windows write one) is allowed by YAML at the start and
  // dropped; UTF-16 or UTF-32 text is named as such rather than as its first NUL byte.
  if (raw.compare(0, 3, "\xEF\xBB\xBF") == 0) raw.erase(0, 3);
  if (raw.compare(0, 2, "\xFF\xFE") == 0 || raw.compare(0, 2, "\xFE\xFF") == 0 ||
      raw.compare(0, 4, std::string("\0\0\xFE\xFF", 4)) == 0)
    fail("file", "UTF-16 or UTF-32 text (its byte order mark); save it as UTF-8");
  // YAML text is printable (other readers refuse control characters, and a NUL ends C strings).
  int line = 1, column = 1;
  for (const char ch : raw) {
    const unsigned char c = static_cast<unsigned char>(ch);
    if ((c < 0x20 && c != '\t' && c != '\n' && c != '\r') || c == 0x7f) {
      char code[8];
      std::snprintf(code, sizeof code, "0x%02x", c);
      fail("line " + std::to_string(line) + ", column " + std::to_string(column),
           std::string("control character ") + code + " (YAML text is printable)");
    }
    if (c == '\n') {
      ++line;
      column = 1;
    } else {
      ++column;
    }
  }
  const NormalisedYamlText fixed = normaliseOpenCvYaml(raw);
  inserted_at_ = fixed.inserted_at;
  opencv_dialect_ = fixed.changed();
  // The number of documents is found with yaml-cpp's event parser, two documents at most:
  // YAML::LoadAll (0.7) does not return on some malformed text after the first document (found
  // by fuzzing, fuzz/findings/yaml_loadall_hang).
  const auto place = [&](const YAML::Mark& m) {
    int col = m.column;
    for (const auto& [l, c] : inserted_at_)
      if (l == m.line && c < m.column) --col;
    return "line " + std::to_string(m.line + 1) + ", column " + std::to_string(col + 1);
  };
  try {
    std::istringstream stream(fixed.text);
    YAML::Parser parser(stream);
    DocumentStarts starts;
    if (!parser.HandleNextDocument(starts)) fail("file", "empty (no YAML content)");
    if (parser.HandleNextDocument(starts)) fail(place(starts.last), "several YAML documents; one is expected");
    root_ = YAML::Load(fixed.text);
  } catch (const YAML::Exception& e) {
    if (e.mark.is_null()) fail("file", "not valid YAML: " + e.msg);
    fail(place(e.mark), "not valid YAML: " + e.msg);
  } catch (const std::runtime_error&) {
    throw;
  } catch (const std::exception& e) {
    fail("file", std::string("not valid YAML: ") + e.what());
  }
  if (opencv_dialect_) warnOnce(path, fixed);
  if (root_.IsNull()) fail("file", "empty (no YAML content)");
  if (!root_.IsMap()) fail(root_, "top level", "not a map of keys");

  // Keys: unique strings to every reader (yaml-cpp keeps both of two equal keys, Python the last).
  long nodes = 0;
  std::vector<std::pair<YAML::Node, std::string>> todo{{root_, ""}};
  while (!todo.empty()) {
    const auto [node, at] = todo.back();
    todo.pop_back();
    if (++nodes > kMaxNodes) fail("file", "more than " + std::to_string(kMaxNodes) + " nodes (aliases nested too deep?)");
    if (node.IsMap()) {
      std::set<std::string> keys;
      for (const auto& kv : node) {
        const YAML::Node& key = kv.first;
        const std::string where = at.empty() ? "top level" : at;
        if (!key.IsScalar()) fail(key, where, "a key that is not a string");
        const std::string& name = key.Scalar();
        const std::string child = at.empty() ? name : at + "." + name;
        if (name == "<<" && key.Tag() == "?") fail(key, child, "merge keys are not supported");
        if (key.Tag() == "?" && plainScalarMayNotBeString(name))
          fail(key, child, "a key that other YAML readers do not take for a string; quote it");
        if (!keys.insert(name).second) fail(key, child, "duplicate key");
        todo.emplace_back(kv.second, child);
      }
    } else if (node.IsSequence()) {
      for (std::size_t i = 0; i < node.size(); ++i) todo.emplace_back(node[i], at + "[" + std::to_string(i) + "]");
    }
  }
}

std::string YamlFileReader::where(const YAML::Node& node) const {
  if (!node.IsDefined()) return {};
  const YAML::Mark m = node.Mark();
  if (m.is_null()) return {};
  int col = m.column;
  for (const auto& [l, c] : inserted_at_)
    if (l == m.line && c < m.column) --col;
  return " (line " + std::to_string(m.line + 1) + ", column " + std::to_string(col + 1) + ")";
}

void YamlFileReader::fail(const std::string& key, const std::string& why) const {
  throw std::runtime_error(kind_ + " '" + path_ + "': " + key + ": " + why);
}

void YamlFileReader::fail(const YAML::Node& node, const std::string& key, const std::string& why) const {
  fail(key, why + where(node));
}

bool YamlFileReader::has(const YAML::Node& map, const std::string& name) {
  if (!map.IsMap()) return false;
  const YAML::Node value = map[name];
  return value.IsDefined() && !value.IsNull();
}

void YamlFileReader::onlyKeys(const YAML::Node& node, const std::string& where, const std::set<std::string>& allowed) const {
  if (!node.IsMap()) fail(node, where.empty() ? "top level" : where, "not a map of keys");
  for (const auto& kv : node) {
    const std::string& key = kv.first.Scalar();
    if (!allowed.count(key)) fail(kv.first, where.empty() ? key : where + "." + key, "unknown key");
  }
}

double YamlFileReader::number(const YAML::Node& node, const std::string& key) const {
  if (!node.IsDefined() || node.IsNull()) fail(node, key, "missing");
  if (!node.IsScalar()) fail(node, key, "not a number");
  const std::string& s = node.Scalar();
  if (node.Tag() != "?") fail(node, key, "not a number ('" + s + "' is quoted or tagged)");
  if (isNonFiniteWord(s)) fail(node, key, "not finite");
  if (!isDecimalInteger(s) && !isDecimalFloat(s))
    fail(node, key, "not a number ('" + s + "'; numbers are written like 12, -0.5 or 1.5e-3)");
  double v = 0.0;
  const char* begin = s.data() + (s[0] == '+' ? 1 : 0);
  const auto [end, error] = std::from_chars(begin, s.data() + s.size(), v);
  if (error == std::errc::result_out_of_range) fail(node, key, "out of the range of a double ('" + s + "')");
  if (error != std::errc() || end != s.data() + s.size()) fail(node, key, "not a number ('" + s + "')");
  if (!std::isfinite(v)) fail(node, key, "not finite");
  return v;
}

namespace {

std::string shortNumber(double v) {
  std::ostringstream os;
  os << v;
  return os.str();
}

}  // namespace

double YamlFileReader::number(const YAML::Node& node, const std::string& key, double min, double max) const {
  const double v = number(node, key);
  if (!(v >= min && v <= max))
    fail(node, key, node.Scalar() + " is out of range (" + shortNumber(min) + ".." + shortNumber(max) + ")");
  return v;
}

bool YamlFileReader::boolean(const YAML::Node& node, const std::string& key) const {
  if (!node.IsDefined() || node.IsNull()) fail(node, key, "missing");
  if (!node.IsScalar() || node.Tag() != "?") fail(node, key, "not true or false");
  // YAML 1.2's booleans, which YAML 1.1 readers read the same way.
  static const std::set<std::string> yes = {"true", "True", "TRUE"}, no = {"false", "False", "FALSE"};
  const std::string& s = node.Scalar();
  if (yes.count(s)) return true;
  if (no.count(s)) return false;
  // yes/no/on/off/y/n: a boolean to YAML 1.1 readers (rosparam, PyYAML), a string to YAML 1.2 ones.
  static const std::set<std::string> yaml11 = {"y",  "Y",  "yes", "Yes", "YES", "n",   "N",   "no",
                                               "No", "NO", "on",  "On",  "ON",  "off", "Off", "OFF"};
  if (yaml11.count(s))
    fail(node, key, "'" + s + "' is a boolean to some YAML readers and a string to others; write true or false");
  fail(node, key, "not true or false ('" + s + "')");
}

std::int64_t YamlFileReader::integer(const YAML::Node& node, const std::string& key, std::int64_t min, std::int64_t max) const {
  if (!node.IsDefined() || node.IsNull()) fail(node, key, "missing");
  const std::string range = "an integer in " + std::to_string(min) + ".." + std::to_string(max);
  if (!node.IsScalar() || node.Tag() != "?" || !isDecimalInteger(node.Scalar()))
    fail(node, key, "not " + range + (node.IsScalar() ? " ('" + node.Scalar() + "')" : std::string()));
  const std::string& s = node.Scalar();
  std::int64_t v = 0;
  const char* begin = s.data() + (s[0] == '+' ? 1 : 0);
  const auto [end, error] = std::from_chars(begin, s.data() + s.size(), v);
  if (error != std::errc() || end != s.data() + s.size() || v < min || v > max)
    fail(node, key, "not " + range + " ('" + s + "')");
  return v;
}

std::string YamlFileReader::string(const YAML::Node& node, const std::string& key) const {
  if (!node.IsDefined() || node.IsNull()) fail(node, key, "missing");
  if (!node.IsScalar()) fail(node, key, "not a string");
  const std::string& tag = node.Tag();
  if (tag != "?" && tag != "!" && tag != "tag:yaml.org,2002:str") fail(node, key, "not a string (tagged " + tag + ")");
  if (tag == "?" && plainScalarMayNotBeString(node.Scalar()))
    fail(node, key, "not a string to every YAML reader ('" + node.Scalar() + "'); quote it");
  return node.Scalar();
}

void YamlFileReader::sequence(const YAML::Node& node, const std::string& key, std::size_t n) const {
  if (!node.IsDefined() || node.IsNull()) fail(node, key, "missing");
  if (!node.IsSequence()) fail(node, key, "not a list");
  if (n > 0 && node.size() != n)
    fail(node, key, "expected " + std::to_string(n) + " numbers, got " + std::to_string(node.size()));
}

std::vector<double> YamlFileReader::numbers(const YAML::Node& node, const std::string& key, std::size_t n) const {
  sequence(node, key, n);
  std::vector<double> out;
  for (std::size_t i = 0; i < node.size(); ++i) out.push_back(number(node[i], key + "[" + std::to_string(i) + "]"));
  return out;
}

std::vector<double> YamlFileReader::numbers(const YAML::Node& node, const std::string& key, std::size_t n, double min,
                                            double max) const {
  sequence(node, key, n);
  std::vector<double> out;
  for (std::size_t i = 0; i < node.size(); ++i) out.push_back(number(node[i], key + "[" + std::to_string(i) + "]", min, max));
  return out;
}

Eigen::Vector3d YamlFileReader::vec3(const YAML::Node& node, const std::string& key) const {
  const auto v = numbers(node, key, 3);
  return {v[0], v[1], v[2]};
}

Eigen::Vector3d YamlFileReader::vec3(const YAML::Node& node, const std::string& key, double min, double max) const {
  const auto v = numbers(node, key, 3, min, max);
  return {v[0], v[1], v[2]};
}

std::string yamlDouble(double v) {
  if (std::isnan(v)) return ".nan";
  if (std::isinf(v)) return v > 0 ? ".inf" : "-.inf";
  char buf[64];
  const auto [end, error] = std::to_chars(buf, buf + sizeof buf, v);  // shortest round-trip digits
  if (error != std::errc()) throw std::logic_error("yamlDouble: to_chars failed");
  std::string s(buf, end);
  const std::size_t e = s.find('e');
  const std::string mantissa = s.substr(0, e);
  if (mantissa.find('.') == std::string::npos) s.insert(e == std::string::npos ? s.size() : e, ".0");
  return s;
}

void emitString(YAML::Emitter& out, const std::string& s) {
  if (plainScalarMayNotBeString(s)) out << YAML::DoubleQuoted;
  out << s;
}

void emitDoubles(YAML::Emitter& out, const std::vector<double>& values) {
  out << YAML::Flow << YAML::BeginSeq;
  for (const double v : values) out << yamlDouble(v);
  out << YAML::EndSeq;
}

void writeYamlFile(const YAML::Emitter& out, const std::string& path, const std::string& kind) {
  if (!out.good()) throw std::logic_error(kind + " '" + path + "': YAML emitter: " + out.GetLastError());
  OutputFiles files;
  files.addOutput(path, kind);
  files.write(path, [&](const std::string& temp) { writeFileBytes(temp, kind, std::string(out.c_str()) + "\n"); });
  files.commit();
}

}  // namespace core
}  // namespace mirror_mocap
