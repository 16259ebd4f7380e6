#include "mirror_mocap/core/yaml_check.h"

#include <fstream>
#include <iterator>
#include <sstream>
#include <vector>

namespace mirror_mocap {
namespace core {

std::string yamlIndentationProblem(const std::string& text) {
  // YAML text is printable: OpenCV's parser takes a NUL byte for the end of its buffer and does
  // not return (found by fuzzing); other control characters are rejected with it.
  int line_number = 1;
  for (const char ch : text) {
    const unsigned char c = static_cast<unsigned char>(ch);
    if (c == '\n') ++line_number;
    if ((c < 0x20 && c != '\t' && c != '\n' && c != '\r') || c == 0x7f) {
      std::ostringstream msg;
      msg << "line " << line_number << ": control character 0x" << std::hex << static_cast<int>(c)
          << " (YAML text is printable)";
      return msg.str();
    }
  }
  // Columns of the open block collections; flow collections ([...], {...}) and quoted scalars
  // may continue over lines at any indentation, so lines inside them are not checked.
  std::vector<std::size_t> levels{0};
  int flow_depth = 0;
  char quote = 0;  // the open quote character, if a quoted scalar continues over lines
  bool seen_content = false, seen_document = false, seen_end = false;
  std::istringstream in(text);
  std::string line;
  for (int number = 1; std::getline(in, line); ++number) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::size_t indent = 0;
    while (indent < line.size() && line[indent] == ' ') ++indent;
    const bool blank = indent == line.size() || line[indent] == '#';
    const bool dashes = line.rfind("---", 0) == 0, dots = line.rfind("...", 0) == 0;
    if (dashes || dots) {
      // A document marker stands alone (a comment may follow); OpenCV's parser does not return on
      // text after '...' on its line, nor on content after the document end.
      std::size_t k = 3;
      while (k < line.size() && (line[k] == ' ' || line[k] == '\t')) ++k;
      if (k < line.size() && line[k] != '#') {
        std::ostringstream msg;
        msg << "line " << number << ": text after the document marker '" << line.substr(0, 3) << "'";
        return msg.str();
      }
      if (dots) seen_end = true;
    }
    const bool marker = indent == 0 && (line.rfind("%", 0) == 0 || dashes || dots);
    if (seen_end && !marker && indent < line.size() && line[indent] != '#') {
      std::ostringstream msg;
      msg << "line " << number << ": content after the document end '...'";
      return msg.str();
    }
    if (!blank && !marker && flow_depth == 0 && quote == 0) {
      if (!seen_content) {
        // Every file read here is a map of keys; OpenCV's parser does not return on some text
        // whose top level is a sequence, so only a block map from column 0 is passed on.
        const char c = line[indent];
        const bool sequence = c == '-' && (indent + 1 == line.size() || line[indent + 1] == ' ');
        if (indent != 0 || sequence || c == '[' || c == '{') {
          std::ostringstream msg;
          msg << "line " << number << ": the top level must be a map of keys starting at column 0";
          return msg.str();
        }
      }
      if (indent < line.size() && line[indent] == '\t') {
        std::ostringstream msg;
        msg << "line " << number << ": a tab in the indentation (YAML indents with spaces)";
        return msg.str();
      }
      if (indent > levels.back()) {
        levels.push_back(indent);
      } else {
        std::size_t ended = levels.back();
        while (indent < levels.back()) {
          ended = levels.back();
          levels.pop_back();
        }
        if (indent != levels.back()) {
          std::ostringstream msg;
          msg << "line " << number << ": indented " << indent << " spaces, which matches no enclosing block (it ends the "
              << "block at column " << ended << " but the one around that is at column " << levels.back() << ")";
          return msg.str();
        }
      }
    }
    if (dashes) {
      // OpenCV's parser also does not return on a document marker after content or a second one
      // (several documents); the package's files are one document.
      if (seen_content || seen_document) {
        std::ostringstream msg;
        msg << "line " << number << ": a second document ('---' after " << (seen_document ? "'---'" : "content")
            << "); one document is expected";
        return msg.str();
      }
      seen_document = true;
    }
    if (marker) continue;
    if (!blank) seen_content = true;
    // Track flow brackets and quotes to the end of the line (a '#' after a space starts a comment).
    for (std::size_t k = indent; k < line.size(); ++k) {
      const char c = line[k];
      if (quote) {
        if (c == '\\' && quote == '"') ++k;
        else if (c == quote) quote = 0;
        continue;
      }
      if (c == '#' && (k == 0 || line[k - 1] == ' ' || line[k - 1] == '\t')) break;
      if (c == '"' || c == '\'') {
        // A quote opens a quoted scalar only at the start of a value, not inside a plain word.
        if (k == 0 || std::string(" \t[{,:-").find(line[k - 1]) != std::string::npos) quote = c;
      } else if (c == '[' || c == '{') {
        ++flow_depth;
      } else if ((c == ']' || c == '}') && flow_depth > 0) {
        --flow_depth;
      }
    }
  }
  return {};
}

std::string yamlFileIndentationProblem(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return {};
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  return yamlIndentationProblem(text);
}

}  // namespace core
}  // namespace mirror_mocap
