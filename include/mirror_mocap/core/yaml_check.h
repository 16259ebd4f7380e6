// A structural check of YAML text run before cv::FileStorage parses it: OpenCV 4.6's YAML parser
// does not return on some malformed block indentation (a line dedented to a column that no
// enclosing block uses), on several documents ('---' after content, or twice) and on some text
// whose top level is a sequence, all found by fuzzing, so such text is rejected first: the top
// level must be a block map from column 0 (every file the package reads is one). Also rejected:
// tabs in the indentation. YAML allows such a dedent only inside a multi-line plain scalar, which OpenCV's
// parser does not support anyway; lines inside flow collections ([...], {...}) and quoted scalars
// are not checked. Control characters other than tab, line feed and carriage return (a NUL byte
// makes the parser loop), text after a document marker on its line and content after the
// document end '...' are rejected too.
#pragma once

#include <string>

namespace mirror_mocap {
namespace core {

// Empty when `text` may be given to cv::FileStorage, else the first problem ("line 4: ...").
std::string yamlIndentationProblem(const std::string& text);

// The same for a file; empty when the file cannot be read (the parser then reports that).
std::string yamlFileIndentationProblem(const std::string& path);

}  // namespace core
}  // namespace mirror_mocap
