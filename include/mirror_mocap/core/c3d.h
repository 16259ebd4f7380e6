// A small reader and writer of C3D motion-capture files (the biomechanics standard, c3d.org).
// No C3D library is packaged for Debian, so the package carries its own.
//
// Supported: the 512-byte header, the parameter section (every group and parameter kept, the
// POINT / ANALOG / TRIAL ones interpreted), 3D points in integer (POINT:SCALE > 0) or float
// (POINT:SCALE < 0) storage, analog samples (read and kept raw, so that points after them are read
// right and a rewrite keeps them), and the three processor formats: Intel (84), DEC (85, VAX
// floats) and MIPS/SGI (86, big-endian). The writer writes the same formats.
//
// Units: C3D keeps positions in POINT:UNITS (normally millimetres). This module keeps them as
// stored; toMarkerFrames / fromMarkerFrames convert to and from metres.
//
// The fourth word of every point sample (C3D convention):
//   negative (−1)  the sample is invalid: coordinates meaningless (written as zero)
//   low byte       residual in units of |POINT:SCALE|; 0 means "not measured by cameras"
//                  (interpolated, filtered or otherwise computed)
//   bits 8..14     camera mask: which cameras saw the point
#pragma once

#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "mirror_mocap/core/types.h"

namespace mirror_mocap {
namespace core {
namespace c3d {

enum class Processor : std::uint8_t { Intel = 84, Dec = 85, Mips = 86 };

// Parameter data types as C3D stores them.
enum class DataType : std::int8_t { Char = -1, Byte = 1, Int16 = 2, Float = 4 };

// One parameter, data kept in host byte order (Int16 as int16, Float as IEEE float).
struct Parameter {
  std::string group;  // upper case as stored
  std::string name;
  std::string description;
  DataType type = DataType::Int16;
  std::vector<int> dimensions;  // C3D order: first dimension varies fastest (string length first)
  std::vector<std::int16_t> ints;
  std::vector<float> floats;
  std::vector<std::uint8_t> bytes;  // Byte and Char data
  bool locked = false;

  std::size_t elementCount() const;
  // Char parameters: the strings of the last dimensions, trailing blanks removed.
  std::vector<std::string> strings() const;
  // First element as a number (Int16, Byte or Float); throws if empty or Char.
  double number(std::size_t index = 0) const;

  static Parameter makeInt(const std::string& group, const std::string& name, std::vector<std::int16_t> values,
                           bool scalar = true);
  static Parameter makeFloat(const std::string& group, const std::string& name, std::vector<float> values, bool scalar = true);
  static Parameter makeString(const std::string& group, const std::string& name, const std::string& value);
  // A 2D char array: every string padded with blanks to the longest (at least min_length).
  static Parameter makeStrings(const std::string& group, const std::string& name, const std::vector<std::string>& values,
                               int min_length = 1);
};

struct Group {
  int id = 0;  // 1..127
  std::string name;
  std::string description;
  bool locked = false;
};

struct PointSample {
  float x = 0.0f;  // POINT:UNITS
  float y = 0.0f;
  float z = 0.0f;
  float residual = -1.0f;        // POINT:UNITS; negative = invalid sample
  std::uint8_t camera_mask = 0;  // bit k: camera k+1 contributed

  bool valid() const { return residual >= 0.0f; }
};

struct File {
  Processor processor = Processor::Intel;
  // Storage of 3D and analog data: > 0 integer with this scale (units per bit), < 0 float
  // (its magnitude still scales the residual). POINT:SCALE.
  float point_scale = -0.01f;
  double point_rate = 0.0;  // Hz
  std::string point_units = "mm";
  int first_frame = 1;  // C3D frames are 1-based
  int max_interpolation_gap = 0;
  std::vector<std::string> labels;        // POINT:LABELS (+LABELS2, ...), one per point
  std::vector<std::string> descriptions;  // POINT:DESCRIPTIONS, may be empty
  // frames[f][p]
  std::vector<std::vector<PointSample>> frames;

  // Analog channels, stored raw (before ANALOG:OFFSET/SCALE/GEN_SCALE), frame-major:
  // analog[(f * analog_samples_per_frame + s) * analog_labels.size() + c].
  int analog_samples_per_frame = 0;  // per channel per point frame
  double analog_rate = 0.0;
  std::vector<std::string> analog_labels;
  std::vector<float> analog;
  bool analog_unsigned = false;  // ANALOG:FORMAT "UNSIGNED" (integer files)

  // Every group and parameter as read. The writer regenerates the POINT/ANALOG/TRIAL entries it
  // owns from the fields above and copies the others unchanged.
  std::vector<Group> groups;
  std::vector<Parameter> parameters;

  int pointCount() const { return static_cast<int>(labels.size()); }
  int frameCount() const { return static_cast<int>(frames.size()); }
  int lastFrame() const { return first_frame + frameCount() - 1; }
  int analogChannels() const { return static_cast<int>(analog_labels.size()); }
  const Parameter* findParameter(const std::string& group, const std::string& name) const;
  // Index of the point with this label, or -1.
  int pointIndex(const std::string& label) const;
};

class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Throws c3d::Error naming the file and what is wrong (truncated, bad magic, inconsistent counts).
File read(const std::string& path);
File readFromBuffer(const std::vector<std::uint8_t>& bytes, const std::string& source_name = "buffer");

// Throws c3d::Error when the file cannot be written or the content does not fit C3D (more than
// 32767 points, labels longer than 255 characters, frames of different sizes, ...).
void write(const File& file, const std::string& path);
std::vector<std::uint8_t> writeToBuffer(const File& file);

// ---- Mirror MoCap markers <-> C3D ------------------------------------------------------------
// Marker status in the residual word:
//   TRACKED    residual > 0: (1 + round(254 * (1 - quality))) * |scale| (a low residual for a good
//              marker; the tracker has no per-marker residual in mm), camera mask = Marker views
//   ESTIMATED  residual 0 (C3D: "not measured by cameras"), camera mask 0, coordinates kept
//   LOST       residual −1, coordinates 0
// Markers are columns in the order of `marker_ids` (or of the first frame when empty), labelled
// by their names (m<id> when unnamed). Positions metres -> mm. Frames are written in stamp order
// (trajectory_export.h's stampOrder: stable, equal stamps each written, in their order).
struct MarkerExportOptions {
  double rate_hz = 0.0;  // 0: from the frame stamps (median spacing)
  float scale = -0.01f;  // float storage; residual resolution 0.01 mm
  int first_frame = 1;
};
File fromMarkerFrames(const std::vector<MarkerFrame>& frames, const MarkerExportOptions& options = {});
// Inverse mapping (metres; stamps = (frame index) / rate; ids = column indices unless labels
// are m<id>). Status from the residual as above.
std::vector<MarkerFrame> toMarkerFrames(const File& file);
// write(fromMarkerFrames(frames, options), path).
void writeMarkers(const std::vector<MarkerFrame>& frames, const std::string& path, const MarkerExportOptions& options = {});

}  // namespace c3d
}  // namespace core
}  // namespace mirror_mocap
