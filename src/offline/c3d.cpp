#include "mirror_mocap/core/c3d.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstring>
#include <fstream>
#include <iterator>
#include <limits>
#include <map>
#include <sstream>

#include "mirror_mocap/core/output_files.h"
#include "mirror_mocap/core/trajectory_export.h"

namespace mirror_mocap {
namespace core {
namespace c3d {

namespace {

constexpr std::size_t kBlock = 512;
constexpr std::uint8_t kHeaderMagic = 0x50;

std::string upper(std::string s) {
  for (char& c : s) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  return s;
}

std::string rtrim(std::string s) {
  while (!s.empty() && (s.back() == ' ' || s.back() == '\0')) s.pop_back();
  return s;
}

// Numbers in the byte order and float format of one processor type.
class Codec {
 public:
  explicit Codec(Processor p) : processor_(p) {}

  std::uint16_t u16(const std::uint8_t* b) const {
    if (processor_ == Processor::Mips) return static_cast<std::uint16_t>((b[0] << 8) | b[1]);
    return static_cast<std::uint16_t>(b[0] | (b[1] << 8));
  }
  std::int16_t i16(const std::uint8_t* b) const { return static_cast<std::int16_t>(u16(b)); }

  float f32(const std::uint8_t* b) const {
    std::uint32_t u = 0;
    switch (processor_) {
      case Processor::Intel:
        u = static_cast<std::uint32_t>(b[0]) | (static_cast<std::uint32_t>(b[1]) << 8) |
            (static_cast<std::uint32_t>(b[2]) << 16) | (static_cast<std::uint32_t>(b[3]) << 24);
        return bitsToFloat(u);
      case Processor::Mips:
        u = (static_cast<std::uint32_t>(b[0]) << 24) | (static_cast<std::uint32_t>(b[1]) << 16) |
            (static_cast<std::uint32_t>(b[2]) << 8) | static_cast<std::uint32_t>(b[3]);
        return bitsToFloat(u);
      case Processor::Dec: {
        // VAX F: two little-endian 16-bit words, the first holding sign, exponent (bias 128) and
        // the high mantissa; the mantissa is 0.1f rather than IEEE's 1.f, so after swapping the
        // words the IEEE reading is 4 times the value. Exponent 0 is zero.
        u = (static_cast<std::uint32_t>(b[1]) << 24) | (static_cast<std::uint32_t>(b[0]) << 16) |
            (static_cast<std::uint32_t>(b[3]) << 8) | static_cast<std::uint32_t>(b[2]);
        if (((u >> 23) & 0xffu) == 0) return 0.0f;
        return bitsToFloat(u) / 4.0f;
      }
    }
    return 0.0f;
  }

  void putU16(std::vector<std::uint8_t>& out, std::uint16_t v) const {
    if (processor_ == Processor::Mips) {
      out.push_back(static_cast<std::uint8_t>(v >> 8));
      out.push_back(static_cast<std::uint8_t>(v & 0xff));
    } else {
      out.push_back(static_cast<std::uint8_t>(v & 0xff));
      out.push_back(static_cast<std::uint8_t>(v >> 8));
    }
  }
  void putI16(std::vector<std::uint8_t>& out, std::int16_t v) const { putU16(out, static_cast<std::uint16_t>(v)); }

  void putF32(std::vector<std::uint8_t>& out, float v) const {
    std::uint32_t u = floatToBits(v);
    switch (processor_) {
      case Processor::Intel:
        for (int k = 0; k < 4; ++k) out.push_back(static_cast<std::uint8_t>((u >> (8 * k)) & 0xff));
        return;
      case Processor::Mips:
        for (int k = 3; k >= 0; --k) out.push_back(static_cast<std::uint8_t>((u >> (8 * k)) & 0xff));
        return;
      case Processor::Dec: {
        if (v == 0.0f || !std::isfinite(v)) {
          if (!std::isfinite(v)) throw Error("C3D: a non-finite float cannot be written in DEC format");
          out.insert(out.end(), 4, 0);
          return;
        }
        u = floatToBits(v * 4.0f);
        out.push_back(static_cast<std::uint8_t>((u >> 16) & 0xff));
        out.push_back(static_cast<std::uint8_t>((u >> 24) & 0xff));
        out.push_back(static_cast<std::uint8_t>(u & 0xff));
        out.push_back(static_cast<std::uint8_t>((u >> 8) & 0xff));
        return;
      }
    }
  }

 private:
  static float bitsToFloat(std::uint32_t u) {
    float f;
    std::memcpy(&f, &u, sizeof f);
    return f;
  }
  static std::uint32_t floatToBits(float f) {
    std::uint32_t u;
    std::memcpy(&u, &f, sizeof u);
    return u;
  }
  Processor processor_;
};

// Bounds-checked view of the file bytes.
class Reader {
 public:
  Reader(const std::vector<std::uint8_t>& bytes, const std::string& name) : bytes_(bytes), name_(name) {}
  const std::uint8_t* at(std::size_t offset, std::size_t length, const char* what) const {
    if (offset > bytes_.size() || length > bytes_.size() - offset) {
      std::ostringstream msg;
      msg << "C3D file '" << name_ << "' is truncated: " << what << " needs bytes " << offset << ".." << offset + length
          << " but the file has " << bytes_.size();
      throw Error(msg.str());
    }
    return bytes_.data() + offset;
  }
  std::size_t size() const { return bytes_.size(); }
  [[noreturn]] void fail(const std::string& what) const { throw Error("C3D file '" + name_ + "': " + what); }

 private:
  const std::vector<std::uint8_t>& bytes_;
  const std::string& name_;
};

bool isNumbered(const std::string& name, const std::string& base) {
  // BASE, BASE2, BASE3, ...
  if (name.compare(0, base.size(), base) != 0) return false;
  for (std::size_t k = base.size(); k < name.size(); ++k)
    if (!std::isdigit(static_cast<unsigned char>(name[k]))) return false;
  return true;
}

// The strings of BASE, BASE2, BASE3... in order.
std::vector<std::string> numberedStrings(const File& f, const std::string& group, const std::string& base) {
  std::vector<std::string> out;
  for (int k = 1;; ++k) {
    const Parameter* p = f.findParameter(group, k == 1 ? base : base + std::to_string(k));
    if (!p) break;
    const std::vector<std::string> s = p->strings();
    out.insert(out.end(), s.begin(), s.end());
  }
  return out;
}

int residualWord(const PointSample& s, float scale) {
  if (!s.valid()) return -1;
  const float unit = std::fabs(scale);
  const long r = unit > 0.0f ? std::lround(s.residual / unit) : 0;
  return static_cast<int>(((s.camera_mask & 0x7fu) << 8) | static_cast<unsigned>(std::clamp<long>(r, 0, 255)));
}

void decodeResidualWord(int word, float scale, PointSample& s) {
  if (word < 0) {
    s.residual = -1.0f;
    s.camera_mask = 0;
    return;
  }
  s.residual = static_cast<float>(word & 0xff) * std::fabs(scale);
  s.camera_mask = static_cast<std::uint8_t>((word >> 8) & 0x7f);
}

}  // namespace

// ---- Parameter -------------------------------------------------------------------------------

std::size_t Parameter::elementCount() const {
  std::size_t n = 1;
  for (int d : dimensions) n *= static_cast<std::size_t>(d);
  return n;
}

std::vector<std::string> Parameter::strings() const {
  std::vector<std::string> out;
  if (type != DataType::Char) return out;
  if (dimensions.empty()) {
    out.push_back(rtrim(std::string(bytes.begin(), bytes.end())));
    return out;
  }
  const std::size_t len = static_cast<std::size_t>(dimensions[0]);
  const std::size_t count = len == 0 ? 0 : bytes.size() / len;
  for (std::size_t k = 0; k < count; ++k)
    out.push_back(
        rtrim(std::string(bytes.begin() + static_cast<long>(k * len), bytes.begin() + static_cast<long>((k + 1) * len))));
  return out;
}

double Parameter::number(std::size_t index) const {
  switch (type) {
    case DataType::Int16:
      if (index < ints.size()) return ints[index];
      break;
    case DataType::Float:
      if (index < floats.size()) return floats[index];
      break;
    case DataType::Byte:
      if (index < bytes.size()) return bytes[index];
      break;
    case DataType::Char: throw Error("C3D parameter " + group + ":" + name + " is text, not a number");
  }
  throw Error("C3D parameter " + group + ":" + name + " has no element " + std::to_string(index));
}

Parameter Parameter::makeInt(const std::string& group, const std::string& name, std::vector<std::int16_t> values, bool scalar) {
  Parameter p;
  p.group = group;
  p.name = name;
  p.type = DataType::Int16;
  if (!(scalar && values.size() == 1)) p.dimensions = {static_cast<int>(values.size())};
  p.ints = std::move(values);
  return p;
}

Parameter Parameter::makeFloat(const std::string& group, const std::string& name, std::vector<float> values, bool scalar) {
  Parameter p;
  p.group = group;
  p.name = name;
  p.type = DataType::Float;
  if (!(scalar && values.size() == 1)) p.dimensions = {static_cast<int>(values.size())};
  p.floats = std::move(values);
  return p;
}

Parameter Parameter::makeString(const std::string& group, const std::string& name, const std::string& value) {
  Parameter p;
  p.group = group;
  p.name = name;
  p.type = DataType::Char;
  p.dimensions = {static_cast<int>(value.size())};
  p.bytes.assign(value.begin(), value.end());
  return p;
}

Parameter Parameter::makeStrings(const std::string& group, const std::string& name, const std::vector<std::string>& values,
                                 int min_length) {
  Parameter p;
  p.group = group;
  p.name = name;
  p.type = DataType::Char;
  std::size_t len = static_cast<std::size_t>(std::max(min_length, 1));
  for (const std::string& v : values) len = std::max(len, v.size());
  p.dimensions = {static_cast<int>(len), static_cast<int>(values.size())};
  for (const std::string& v : values) {
    p.bytes.insert(p.bytes.end(), v.begin(), v.end());
    p.bytes.insert(p.bytes.end(), len - v.size(), ' ');
  }
  return p;
}

const Parameter* File::findParameter(const std::string& group, const std::string& name) const {
  const std::string g = upper(group), n = upper(name);
  for (const Parameter& p : parameters)
    if (upper(p.group) == g && upper(p.name) == n) return &p;
  return nullptr;
}

int File::pointIndex(const std::string& label) const {
  for (std::size_t k = 0; k < labels.size(); ++k)
    if (labels[k] == label) return static_cast<int>(k);
  return -1;
}

// ---- Reading ---------------------------------------------------------------------------------

File read(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error("cannot open C3D file '" + path + "'");
  std::vector<std::uint8_t> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  return readFromBuffer(bytes, path);
}

namespace {

// The header block's 16-bit words and floats, numbered from 1 as in the spec.
struct HeaderWords {
  const Codec& codec;
  const std::uint8_t* header;
  std::uint16_t word(int k) const { return codec.u16(header + 2 * (k - 1)); }
  float real(int k) const { return codec.f32(header + 2 * (k - 1)); }
};

// Where the sections lie, from the header block and the parameter section's own header.
struct Sections {
  const std::uint8_t* header = nullptr;
  std::size_t param_offset = 0;       // bytes
  std::size_t param_end = 0;          // bytes, within the file
  std::size_t header_data_start = 0;  // header word 9: the data section's block (0: POINT:DATA_START)
};

// The header block and the processor type (f.processor).
Sections readSections(const Reader& rd, File& f) {
  Sections s;
  s.header = rd.at(0, kBlock, "the header block");
  if (s.header[1] != kHeaderMagic) {
    std::ostringstream msg;
    msg << "not a C3D file (byte 2 is " << int(s.header[1]) << ", expected 80)";
    rd.fail(msg.str());
  }
  const std::size_t param_block = s.header[0];
  if (param_block < 2) rd.fail("parameter section block number " + std::to_string(param_block) + " < 2");
  s.param_offset = (param_block - 1) * kBlock;
  const std::uint8_t* param_header = rd.at(s.param_offset, 4, "the parameter section header");
  const int processor_byte = param_header[3];
  if (processor_byte < 84 || processor_byte > 86)
    rd.fail("unknown processor type " + std::to_string(processor_byte) + " (expected 84 Intel, 85 DEC, 86 MIPS)");
  f.processor = static_cast<Processor>(processor_byte);

  // Parameter section: blocks as counted in its header; some writers leave the count 0, so
  // fall back to the data start block.
  std::size_t param_blocks = param_header[2];
  s.header_data_start = HeaderWords{Codec(f.processor), s.header}.word(9);
  if (param_blocks == 0 && s.header_data_start > param_block) param_blocks = s.header_data_start - param_block;
  s.param_end = std::min(rd.size(), s.param_offset + param_blocks * kBlock);
  return s;
}

// A group record's description, at q (after the name and the offset to the next record).
Group readGroup(const Reader& rd, std::size_t q, int id, const std::string& name, bool locked) {
  Group g;
  g.id = id;
  g.name = name;
  g.locked = locked;
  const std::size_t dlen = *rd.at(q, 1, "a group description length");
  const std::uint8_t* d = rd.at(q + 1, dlen, "a group description");
  g.description.assign(d, d + dlen);
  return g;
}

// A parameter record's type, dimensions, data and description, at q.
Parameter readParameter(const Reader& rd, const Codec& codec, std::size_t q, const std::string& name, bool locked) {
  Parameter p;
  p.name = name;
  p.locked = locked;
  const std::uint8_t* td = rd.at(q, 2, "a parameter type");
  const int type = static_cast<std::int8_t>(td[0]);
  if (type != -1 && type != 1 && type != 2 && type != 4)
    rd.fail("parameter " + name + " has unknown data type " + std::to_string(type));
  p.type = static_cast<DataType>(type);
  const std::size_t ndims = td[1];
  const std::uint8_t* dims = rd.at(q + 2, ndims, "parameter dimensions");
  for (std::size_t k = 0; k < ndims; ++k) p.dimensions.push_back(dims[k]);
  q += 2 + ndims;
  const std::size_t elem = static_cast<std::size_t>(std::abs(type));
  // The product of up to 255 one-byte dimensions overflows size_t (and count * elem with
  // it), so bound it by the bytes left in the file while multiplying.
  std::size_t count = 1;
  for (int d : p.dimensions) {
    if (d == 0) {
      count = 0;
      break;
    }
    count *= static_cast<std::size_t>(d);
    if (count > rd.size() / elem) rd.fail("parameter " + name + " declares more data than the file holds");
  }
  const std::uint8_t* data = rd.at(q, count * elem, ("the data of parameter " + name).c_str());
  switch (p.type) {
    case DataType::Int16:
      for (std::size_t k = 0; k < count; ++k) p.ints.push_back(codec.i16(data + 2 * k));
      break;
    case DataType::Float:
      for (std::size_t k = 0; k < count; ++k) p.floats.push_back(codec.f32(data + 4 * k));
      break;
    case DataType::Byte:
    case DataType::Char: p.bytes.assign(data, data + count); break;
  }
  q += count * elem;
  const std::size_t dlen = *rd.at(q, 1, "a parameter description length");
  const std::uint8_t* d = rd.at(q + 1, dlen, "a parameter description");
  p.description.assign(d, d + dlen);
  return p;
}

// The parameter section's groups and parameters (f.groups, f.parameters with their group names).
void readParameters(const Reader& rd, const std::vector<std::uint8_t>& bytes, const Codec& codec, const Sections& sections,
                    File& f) {
  std::map<int, std::string> group_names;
  std::vector<std::pair<int, Parameter>> params;  // group id, parameter
  std::size_t pos = sections.param_offset + 4;
  while (pos + 2 <= sections.param_end) {
    const std::int8_t name_len = static_cast<std::int8_t>(bytes[pos]);
    const std::int8_t group_id = static_cast<std::int8_t>(bytes[pos + 1]);
    if (name_len == 0) break;
    const std::size_t len = static_cast<std::size_t>(std::abs(int(name_len)));
    const std::uint8_t* name_bytes = rd.at(pos + 2, len + 2, "a parameter name");
    const std::string name(name_bytes, name_bytes + len);
    const std::size_t off_pos = pos + 2 + len;
    const std::size_t next_offset = codec.u16(bytes.data() + off_pos);
    if (group_id < 0) {
      f.groups.push_back(readGroup(rd, off_pos + 2, -group_id, name, name_len < 0));
      group_names[f.groups.back().id] = name;
    } else if (group_id > 0) {
      params.emplace_back(group_id, readParameter(rd, codec, off_pos + 2, name, name_len < 0));
    }
    if (next_offset == 0) break;
    pos = off_pos + next_offset;
  }
  for (auto& gp : params) {
    auto it = group_names.find(gp.first);
    gp.second.group = it != group_names.end() ? it->second : "GROUP" + std::to_string(gp.first);
    f.parameters.push_back(std::move(gp.second));
  }
}

// A numeric parameter's first element, or `fallback` when there is none.
double parameterNumber(const File& f, const char* group, const char* name, double fallback) {
  const Parameter* p = f.findParameter(group, name);
  return (p && p->type != DataType::Char && p->elementCount() > 0) ? p->number() : fallback;
}

// POINT: scale, rate, units and the data section's block, the header as fallback. Returns the
// number of points.
int interpretPoints(const Reader& rd, const HeaderWords& h, const Sections& sections, File& f, std::size_t* data_start) {
  const Parameter* used = f.findParameter("POINT", "USED");
  // USED is a signed word in the spec but counts above 32767 are written unsigned.
  const int num_points =
      used && used->type == DataType::Int16 && !used->ints.empty() ? static_cast<std::uint16_t>(used->ints[0]) : h.word(2);
  f.point_scale = static_cast<float>(parameterNumber(f, "POINT", "SCALE", h.real(7)));
  if (f.point_scale == 0.0f) rd.fail("POINT:SCALE is 0");
  f.point_rate = h.real(11);
  if (!(f.point_rate > 0.0)) f.point_rate = parameterNumber(f, "POINT", "RATE", 0.0);
  f.max_interpolation_gap = h.word(6);
  if (const Parameter* u = f.findParameter("POINT", "UNITS"); u && u->type == DataType::Char) {
    const auto s = u->strings();
    if (!s.empty()) f.point_units = s[0];
  }
  *data_start = sections.header_data_start;
  if (*data_start == 0) *data_start = static_cast<std::size_t>(parameterNumber(f, "POINT", "DATA_START", 0));
  if (*data_start < 2) rd.fail("data start block " + std::to_string(*data_start) + " < 2");
  return num_points;
}

// The frame range (f.first_frame, *first, *last): the header's, or TRIAL's 32-bit frame numbers
// of a long trial. Returns the number of frames.
long interpretFrames(const Reader& rd, const HeaderWords& h, File& f, long* first_out, long* last_out) {
  long first = h.word(4);
  long last = h.word(5);
  // Long trials: TRIAL:ACTUAL_START_FIELD / END_FIELD hold 32-bit frame numbers as two words.
  const Parameter* ts = f.findParameter("TRIAL", "ACTUAL_START_FIELD");
  const Parameter* te = f.findParameter("TRIAL", "ACTUAL_END_FIELD");
  if (ts && te && ts->type == DataType::Int16 && te->type == DataType::Int16 && ts->ints.size() >= 2 && te->ints.size() >= 2) {
    first = static_cast<std::uint16_t>(ts->ints[0]) | (static_cast<long>(static_cast<std::uint16_t>(ts->ints[1])) << 16);
    last = static_cast<std::uint16_t>(te->ints[0]) | (static_cast<long>(static_cast<std::uint16_t>(te->ints[1])) << 16);
  } else if (last == 0xffff) {
    // The header's last frame saturated at 16 bits: POINT:LONG_FRAMES (a float) has the count.
    const double long_frames = parameterNumber(f, "POINT", "LONG_FRAMES", 0.0);
    if (std::isfinite(long_frames) && long_frames > static_cast<double>(last - first + 1) && long_frames < 2147483647.0)
      last = first + static_cast<long>(long_frames) - 1;
  }
  const long num_frames = std::max(0L, last - first + 1);
  if (num_frames == 0) last = first - 1;
  if (first > std::numeric_limits<int>::max() - num_frames)
    rd.fail("frames " + std::to_string(first) + ".." + std::to_string(last) + " exceed the frame numbers this reader keeps");
  f.first_frame = static_cast<int>(first);
  *first_out = first;
  *last_out = last;
  return num_frames;
}

// Point labels and descriptions, one per point ("pointN" where a label is missing).
void labelPoints(File& f, int num_points) {
  f.labels = numberedStrings(f, "POINT", "LABELS");
  f.labels.resize(static_cast<std::size_t>(num_points));
  for (int k = 0; k < num_points; ++k)
    if (f.labels[static_cast<std::size_t>(k)].empty()) f.labels[static_cast<std::size_t>(k)] = "point" + std::to_string(k + 1);
  f.descriptions = numberedStrings(f, "POINT", "DESCRIPTIONS");
  if (!f.descriptions.empty()) f.descriptions.resize(static_cast<std::size_t>(num_points));
}

// ANALOG: channels, samples per point frame, rate, labels and format.
void interpretAnalog(const Reader& rd, const HeaderWords& h, File& f) {
  const int analog_total = h.word(3);  // analog values per point frame (channels x samples)
  int channels = static_cast<int>(parameterNumber(f, "ANALOG", "USED", 0));
  if (channels <= 0 && analog_total > 0) {
    const int spf = h.word(10) > 0 ? h.word(10) : 1;
    channels = analog_total / spf;
  }
  if (channels > 0) {
    if (analog_total % channels != 0) {
      std::ostringstream msg;
      msg << "header word 3 (" << analog_total << " analog values a frame) is not a multiple of ANALOG:USED (" << channels << ")";
      rd.fail(msg.str());
    }
    f.analog_samples_per_frame = analog_total / channels;
  }
  f.analog_rate = parameterNumber(f, "ANALOG", "RATE", f.point_rate * f.analog_samples_per_frame);
  if (channels > 0) {
    f.analog_labels = numberedStrings(f, "ANALOG", "LABELS");
    f.analog_labels.resize(static_cast<std::size_t>(channels));
    for (int k = 0; k < channels; ++k)
      if (f.analog_labels[static_cast<std::size_t>(k)].empty())
        f.analog_labels[static_cast<std::size_t>(k)] = "channel" + std::to_string(k + 1);
  }
  if (const Parameter* fm = f.findParameter("ANALOG", "FORMAT"); fm && fm->type == DataType::Char) {
    const auto s = fm->strings();
    f.analog_unsigned = !s.empty() && upper(s[0]) == "UNSIGNED";
  }
}

// The data section: every frame's points and analog values (f.frames, f.analog).
void readData(const Reader& rd, const std::vector<std::uint8_t>& bytes, const Codec& codec, std::size_t data_start,
              int num_points, long num_frames, long first, long last, File& f) {
  const bool is_float = f.point_scale < 0.0f;
  const std::size_t w = is_float ? 4 : 2;
  const std::size_t analog_values = static_cast<std::size_t>(f.analog_samples_per_frame) * f.analog_labels.size();
  const std::size_t frame_bytes = static_cast<std::size_t>(num_points) * 4 * w + analog_values * w;
  const std::size_t data_offset = (data_start - 1) * kBlock;
  // Frames without points or analog values hold nothing: keep none (a declared count alone
  // could make the reader allocate billions of empty frames).
  if (frame_bytes == 0) num_frames = 0;
  if (num_frames > 0) {
    const std::size_t available = rd.size() > data_offset ? (rd.size() - data_offset) / frame_bytes : 0;
    if (available < static_cast<std::size_t>(num_frames)) {
      std::ostringstream msg;
      msg << "is truncated: " << num_frames << " frames declared (" << first << ".." << last << ", " << num_points << " points, "
          << analog_values << " analog values each) but data for " << available;
      rd.fail(msg.str());
    }
  }
  const float scale = f.point_scale;
  f.frames.assign(static_cast<std::size_t>(num_frames), std::vector<PointSample>(static_cast<std::size_t>(num_points)));
  f.analog.resize(static_cast<std::size_t>(num_frames) * analog_values);
  for (long fr = 0; fr < num_frames; ++fr) {
    const std::uint8_t* b = bytes.data() + data_offset + static_cast<std::size_t>(fr) * frame_bytes;
    std::vector<PointSample>& out = f.frames[static_cast<std::size_t>(fr)];
    for (int p = 0; p < num_points; ++p, b += 4 * w) {
      PointSample& s = out[static_cast<std::size_t>(p)];
      int residual_word;
      if (is_float) {
        s.x = codec.f32(b);
        s.y = codec.f32(b + 4);
        s.z = codec.f32(b + 8);
        const float r = codec.f32(b + 12);
        residual_word = r < 0.0f ? -1 : static_cast<int>(std::lround(r)) & 0xffff;
        if (residual_word > 0x7fff) residual_word = -1;
      } else {
        s.x = codec.i16(b) * scale;
        s.y = codec.i16(b + 2) * scale;
        s.z = codec.i16(b + 4) * scale;
        residual_word = codec.i16(b + 6);
      }
      decodeResidualWord(residual_word, scale, s);
    }
    float* a = f.analog.data() + static_cast<std::size_t>(fr) * analog_values;
    for (std::size_t k = 0; k < analog_values; ++k, b += w) {
      if (is_float)
        a[k] = codec.f32(b);
      else
        a[k] = f.analog_unsigned ? static_cast<float>(codec.u16(b)) : static_cast<float>(codec.i16(b));
    }
  }
}

}  // namespace

File readFromBuffer(const std::vector<std::uint8_t>& bytes, const std::string& source_name) {
  const Reader rd(bytes, source_name);
  File f;
  const Sections sections = readSections(rd, f);
  const Codec codec(f.processor);
  const HeaderWords h{codec, sections.header};
  readParameters(rd, bytes, codec, sections, f);
  std::size_t data_start = 0;
  const int num_points = interpretPoints(rd, h, sections, f, &data_start);
  long first = 0, last = 0;
  const long num_frames = interpretFrames(rd, h, f, &first, &last);
  labelPoints(f, num_points);
  interpretAnalog(rd, h, f);
  readData(rd, bytes, codec, data_start, num_points, num_frames, first, last, f);
  return f;
}

// ---- Writing ---------------------------------------------------------------------------------

namespace {

bool ownedByWriter(const Parameter& p) {
  const std::string g = upper(p.group), n = upper(p.name);
  if (g == "POINT")
    return n == "USED" || n == "SCALE" || n == "RATE" || n == "DATA_START" || n == "FRAMES" || n == "UNITS" ||
           n == "LONG_FRAMES" || isNumbered(n, "LABELS") || isNumbered(n, "DESCRIPTIONS");
  if (g == "ANALOG") return n == "USED" || n == "RATE" || n == "FORMAT" || isNumbered(n, "LABELS");
  if (g == "TRIAL") return n == "ACTUAL_START_FIELD" || n == "ACTUAL_END_FIELD";
  return false;
}

void checkName(const std::string& name) {
  if (name.empty() || name.size() > 127) throw Error("C3D: group/parameter name '" + name + "' must be 1..127 characters");
}

void appendNumbered(std::vector<Parameter>& out, const std::string& group, const std::string& base,
                    const std::vector<std::string>& values) {
  constexpr std::size_t kMaxPerParameter = 255;  // a dimension is one byte
  for (std::size_t start = 0, k = 1; start < values.size() || k == 1; start += kMaxPerParameter, ++k) {
    const std::size_t end = std::min(values.size(), start + kMaxPerParameter);
    std::vector<std::string> chunk(values.begin() + static_cast<long>(start), values.begin() + static_cast<long>(end));
    for (const std::string& s : chunk)
      if (s.size() > 255) throw Error("C3D: " + group + ":" + base + " entry '" + s.substr(0, 20) + "...' is longer than 255");
    out.push_back(Parameter::makeStrings(group, k == 1 ? base : base + std::to_string(k), chunk));
    if (end >= values.size()) break;
  }
}

std::vector<std::uint8_t> serialiseParameters(const std::vector<Group>& groups, const std::vector<Parameter>& params,
                                              const Codec& codec) {
  std::map<std::string, int> ids;
  for (const Group& g : groups) ids[upper(g.name)] = g.id;
  std::vector<std::vector<std::uint8_t>> entries;
  for (const Group& g : groups) {
    checkName(g.name);
    std::vector<std::uint8_t> e;
    e.push_back(static_cast<std::uint8_t>(g.locked ? -static_cast<int>(g.name.size()) : static_cast<int>(g.name.size())));
    e.push_back(static_cast<std::uint8_t>(-g.id));
    e.insert(e.end(), g.name.begin(), g.name.end());
    const std::size_t dlen = std::min<std::size_t>(g.description.size(), 255);
    codec.putU16(e, static_cast<std::uint16_t>(2 + 1 + dlen));
    e.push_back(static_cast<std::uint8_t>(dlen));
    e.insert(e.end(), g.description.begin(), g.description.begin() + static_cast<long>(dlen));
    entries.push_back(std::move(e));
  }
  for (const Parameter& p : params) {
    checkName(p.name);
    const auto it = ids.find(upper(p.group));
    if (it == ids.end()) throw Error("C3D: parameter " + p.group + ":" + p.name + " has no group");
    std::vector<std::uint8_t> body;
    body.push_back(static_cast<std::uint8_t>(static_cast<std::int8_t>(p.type)));
    if (p.dimensions.size() > 7) throw Error("C3D: parameter " + p.group + ":" + p.name + " has more than 7 dimensions");
    body.push_back(static_cast<std::uint8_t>(p.dimensions.size()));
    for (int d : p.dimensions) {
      if (d < 0 || d > 255) throw Error("C3D: parameter " + p.group + ":" + p.name + " has a dimension outside 0..255");
      body.push_back(static_cast<std::uint8_t>(d));
    }
    const std::size_t count = p.elementCount();
    switch (p.type) {
      case DataType::Int16:
        if (p.ints.size() != count) throw Error("C3D: parameter " + p.group + ":" + p.name + " size != dimensions");
        for (std::int16_t v : p.ints) codec.putI16(body, v);
        break;
      case DataType::Float:
        if (p.floats.size() != count) throw Error("C3D: parameter " + p.group + ":" + p.name + " size != dimensions");
        for (float v : p.floats) codec.putF32(body, v);
        break;
      case DataType::Byte:
      case DataType::Char:
        if (p.bytes.size() != count) throw Error("C3D: parameter " + p.group + ":" + p.name + " size != dimensions");
        body.insert(body.end(), p.bytes.begin(), p.bytes.end());
        break;
    }
    const std::size_t dlen = std::min<std::size_t>(p.description.size(), 255);
    body.push_back(static_cast<std::uint8_t>(dlen));
    body.insert(body.end(), p.description.begin(), p.description.begin() + static_cast<long>(dlen));
    if (body.size() + 2 > 0xffff) throw Error("C3D: parameter " + p.group + ":" + p.name + " is too large");
    std::vector<std::uint8_t> e;
    e.push_back(static_cast<std::uint8_t>(p.locked ? -static_cast<int>(p.name.size()) : static_cast<int>(p.name.size())));
    e.push_back(static_cast<std::uint8_t>(it->second));
    e.insert(e.end(), p.name.begin(), p.name.end());
    codec.putU16(e, static_cast<std::uint16_t>(body.size() + 2));
    e.insert(e.end(), body.begin(), body.end());
    entries.push_back(std::move(e));
  }
  std::vector<std::uint8_t> out;
  for (std::size_t k = 0; k < entries.size(); ++k) {
    std::vector<std::uint8_t>& e = entries[k];
    if (k + 1 == entries.size()) {
      // The last entry's offset is 0: the end of the section.
      const std::size_t off_pos = 2 + static_cast<std::size_t>(std::abs(static_cast<std::int8_t>(e[0])));
      e[off_pos] = 0;
      e[off_pos + 1] = 0;
    }
    out.insert(out.end(), e.begin(), e.end());
  }
  return out;
}

}  // namespace

std::vector<std::uint8_t> writeToBuffer(const File& f) {
  const Codec codec(f.processor);
  const std::size_t num_points = f.labels.size();
  if (num_points > 32767) throw Error("C3D: more than 32767 points");
  if (f.point_scale == 0.0f || !std::isfinite(f.point_scale)) throw Error("C3D: POINT:SCALE must be non-zero");
  if (!(f.point_rate > 0.0)) throw Error("C3D: the point rate must be positive");
  for (std::size_t k = 0; k < f.frames.size(); ++k)
    if (f.frames[k].size() != num_points) {
      std::ostringstream msg;
      msg << "C3D: frame " << k << " has " << f.frames[k].size() << " points, the labels name " << num_points;
      throw Error(msg.str());
    }
  const std::size_t channels = f.analog_labels.size();
  const std::size_t analog_values = channels * static_cast<std::size_t>(std::max(f.analog_samples_per_frame, 0));
  if (f.analog.size() != analog_values * f.frames.size())
    throw Error("C3D: analog data size " + std::to_string(f.analog.size()) + " != frames x channels x samples (" +
                std::to_string(analog_values * f.frames.size()) + ")");
  if (analog_values > 0xffff) throw Error("C3D: more than 65535 analog values a frame");
  if (f.first_frame < 1) throw Error("C3D: the first frame must be >= 1");

  // ---- groups and parameters
  std::vector<Group> groups = f.groups;
  auto ensureGroup = [&](const std::string& name, const std::string& description) {
    for (const Group& g : groups)
      if (upper(g.name) == name) return;
    int id = 1;
    for (const Group& g : groups) id = std::max(id, g.id + 1);
    if (id > 127) throw Error("C3D: more than 127 groups");
    groups.push_back(Group{id, name, description, false});
  };
  ensureGroup("POINT", "3-D point parameters");
  ensureGroup("ANALOG", "Analog data parameters");
  ensureGroup("TRIAL", "Trial information");

  const long last = static_cast<long>(f.first_frame) + static_cast<long>(f.frames.size()) - 1;
  std::vector<Parameter> params;
  params.push_back(Parameter::makeInt("POINT", "USED", {static_cast<std::int16_t>(num_points)}));
  params.push_back(Parameter::makeFloat("POINT", "SCALE", {f.point_scale}));
  params.push_back(Parameter::makeFloat("POINT", "RATE", {static_cast<float>(f.point_rate)}));
  params.push_back(Parameter::makeInt("POINT", "DATA_START", {0}));  // filled below
  params.push_back(Parameter::makeInt(
      "POINT", "FRAMES",
      {static_cast<std::int16_t>(static_cast<std::uint16_t>(std::min<std::size_t>(f.frames.size(), 0xffff)))}));
  params.push_back(Parameter::makeFloat("POINT", "LONG_FRAMES", {static_cast<float>(f.frames.size())}));
  params.push_back(Parameter::makeString("POINT", "UNITS", f.point_units));
  appendNumbered(params, "POINT", "LABELS", f.labels);
  if (!f.descriptions.empty()) {
    std::vector<std::string> d = f.descriptions;
    d.resize(num_points);
    appendNumbered(params, "POINT", "DESCRIPTIONS", d);
  }
  params.push_back(Parameter::makeInt("ANALOG", "USED", {static_cast<std::int16_t>(channels)}));
  params.push_back(Parameter::makeFloat("ANALOG", "RATE", {static_cast<float>(f.analog_rate)}));
  if (channels > 0) appendNumbered(params, "ANALOG", "LABELS", f.analog_labels);
  if (f.analog_unsigned) params.push_back(Parameter::makeString("ANALOG", "FORMAT", "UNSIGNED"));
  auto split32 = [](long v) {
    return std::vector<std::int16_t>{static_cast<std::int16_t>(static_cast<std::uint16_t>(v & 0xffff)),
                                     static_cast<std::int16_t>(static_cast<std::uint16_t>((v >> 16) & 0xffff))};
  };
  params.push_back(Parameter::makeInt("TRIAL", "ACTUAL_START_FIELD", split32(f.first_frame), false));
  // An empty trial ends one frame before it starts (the reader then finds 0 frames).
  params.push_back(Parameter::makeInt("TRIAL", "ACTUAL_END_FIELD", split32(last), false));
  for (const Parameter& p : f.parameters)
    if (!ownedByWriter(p)) params.push_back(p);
  // Analog scaling: keep the file's own when it has one per channel, else neutral values, so the
  // raw samples keep their meaning.
  auto hasPerChannel = [&](const char* name) {
    const Parameter* p = f.findParameter("ANALOG", name);
    return p && p->elementCount() == channels;
  };
  if (channels > 0) {
    if (!f.findParameter("ANALOG", "GEN_SCALE")) params.push_back(Parameter::makeFloat("ANALOG", "GEN_SCALE", {1.0f}));
    for (const char* name : {"SCALE", "OFFSET", "UNITS"}) {
      if (hasPerChannel(name)) continue;
      params.erase(std::remove_if(params.begin(), params.end(),
                                  [&](const Parameter& p) { return upper(p.group) == "ANALOG" && upper(p.name) == name; }),
                   params.end());
      if (std::string(name) == "SCALE")
        params.push_back(Parameter::makeFloat("ANALOG", "SCALE", std::vector<float>(channels, 1.0f), false));
      else if (std::string(name) == "OFFSET")
        params.push_back(Parameter::makeInt("ANALOG", "OFFSET", std::vector<std::int16_t>(channels, 0), false));
      else
        params.push_back(Parameter::makeStrings("ANALOG", "UNITS", std::vector<std::string>(channels, "V")));
    }
  }

  std::vector<std::uint8_t> param_bytes = serialiseParameters(groups, params, codec);
  const std::size_t param_blocks = (4 + param_bytes.size() + kBlock - 1) / kBlock;
  if (param_blocks > 255) throw Error("C3D: the parameter section needs more than 255 blocks");
  const std::size_t data_start = 2 + param_blocks;
  // Fill POINT:DATA_START now that the section size is known (same size either way).
  for (Parameter& p : params)
    if (upper(p.group) == "POINT" && upper(p.name) == "DATA_START") p.ints = {static_cast<std::int16_t>(data_start)};
  param_bytes = serialiseParameters(groups, params, codec);

  // ---- header
  std::vector<std::uint8_t> out;
  out.reserve(data_start * kBlock + f.frames.size() * (num_points * 16 + analog_values * 4));
  out.push_back(2);
  out.push_back(kHeaderMagic);
  codec.putU16(out, static_cast<std::uint16_t>(num_points));
  codec.putU16(out, static_cast<std::uint16_t>(analog_values));
  codec.putU16(out, static_cast<std::uint16_t>(std::min<long>(f.first_frame, 0xffff)));
  codec.putU16(out, static_cast<std::uint16_t>(std::min<long>(last, 0xffff)));
  codec.putU16(out, static_cast<std::uint16_t>(std::clamp(f.max_interpolation_gap, 0, 0xffff)));
  codec.putF32(out, f.point_scale);
  codec.putU16(out, static_cast<std::uint16_t>(data_start));
  codec.putU16(out, static_cast<std::uint16_t>(std::max(f.analog_samples_per_frame, 0)));
  codec.putF32(out, static_cast<float>(f.point_rate));
  out.resize(kBlock, 0);

  // ---- parameter section
  out.push_back(1);
  out.push_back(kHeaderMagic);
  out.push_back(static_cast<std::uint8_t>(param_blocks));
  out.push_back(static_cast<std::uint8_t>(f.processor));
  out.insert(out.end(), param_bytes.begin(), param_bytes.end());
  out.resize(data_start * kBlock - kBlock, 0);

  // ---- data
  const bool is_float = f.point_scale < 0.0f;
  const float scale = f.point_scale;
  auto toInt16 = [&](float v, const char* what) {
    const long q = std::lround(v / scale);
    if (!std::isfinite(v) || q < -32768 || q > 32767)
      throw Error(std::string("C3D: ") + what + " " + std::to_string(v) + " does not fit integer storage with scale " +
                  std::to_string(scale));
    return static_cast<std::int16_t>(q);
  };
  for (std::size_t fr = 0; fr < f.frames.size(); ++fr) {
    for (const PointSample& s : f.frames[fr]) {
      const int word = residualWord(s, scale);
      if (is_float) {
        codec.putF32(out, s.x);
        codec.putF32(out, s.y);
        codec.putF32(out, s.z);
        codec.putF32(out, static_cast<float>(word));
      } else {
        codec.putI16(out, toInt16(s.x, "coordinate"));
        codec.putI16(out, toInt16(s.y, "coordinate"));
        codec.putI16(out, toInt16(s.z, "coordinate"));
        codec.putI16(out, static_cast<std::int16_t>(word));
      }
    }
    const float* a = f.analog.data() + fr * analog_values;
    for (std::size_t k = 0; k < analog_values; ++k) {
      if (is_float)
        codec.putF32(out, a[k]);
      else if (f.analog_unsigned)
        codec.putU16(out, static_cast<std::uint16_t>(std::clamp(std::lround(a[k]), 0L, 65535L)));
      else
        codec.putI16(out, static_cast<std::int16_t>(std::clamp(std::lround(a[k]), -32768L, 32767L)));
    }
  }
  out.resize((out.size() + kBlock - 1) / kBlock * kBlock, 0);
  return out;
}

void write(const File& file, const std::string& path) {
  const std::vector<std::uint8_t> bytes = writeToBuffer(file);
  try {
    writeFileBytes(path, "C3D file", std::string(bytes.begin(), bytes.end()));
  } catch (const WriteError& e) {
    throw Error(e.what());
  }
}

// ---- Markers <-> C3D ---------------------------------------------------------------------------

namespace {
constexpr const char* kDescriptionPrefix = "mirror_mocap";
}

File fromMarkerFrames(const std::vector<MarkerFrame>& frames, const MarkerExportOptions& options) {
  if (!(options.scale < 0.0f)) throw Error("C3D export: only float storage (negative scale) is written for markers");
  const MarkerColumns columns = markerColumns(frames);
  File f;
  f.point_scale = options.scale;
  f.first_frame = options.first_frame;
  f.point_rate = options.rate_hz > 0.0 ? options.rate_hz : estimateRate(frames);
  if (!(f.point_rate > 0.0)) throw Error("C3D export: the frame rate is unknown (fewer than two frames); pass it");
  f.point_units = "mm";
  for (const MarkerColumn& c : columns.columns) {
    f.labels.push_back(c.name);
    std::ostringstream d;
    d << kDescriptionPrefix << " id=" << c.id << " colour=" << int(c.colour_class) << " head=" << (c.head_marker ? 1 : 0);
    f.descriptions.push_back(d.str());
  }
  const float unit = std::fabs(options.scale);
  f.frames.reserve(frames.size());
  for (const std::size_t k : stampOrder(frames)) {
    const MarkerFrame& mf = frames[k];
    std::vector<PointSample> row(columns.columns.size());
    for (const MarkerState& m : mf.markers) {
      const int col = columns.indexOf(m.id);
      if (col < 0) continue;
      PointSample& s = row[static_cast<std::size_t>(col)];
      const bool has_position = m.position.allFinite();
      if (m.status == MarkerStatus::Lost || !has_position) continue;  // stays invalid, zero coordinates
      s.x = static_cast<float>(m.position.x() * 1000.0);
      s.y = static_cast<float>(m.position.y() * 1000.0);
      s.z = static_cast<float>(m.position.z() * 1000.0);
      if (m.status == MarkerStatus::Estimated) {
        s.residual = 0.0f;
        s.camera_mask = 0;
      } else {
        const float q = std::clamp(std::isfinite(m.quality) ? m.quality : 0.0f, 0.0f, 1.0f);
        s.residual = static_cast<float>(1 + std::lround(254.0f * (1.0f - q))) * unit;
        s.camera_mask = static_cast<std::uint8_t>(m.views & 0x7f);
      }
    }
    f.frames.push_back(std::move(row));
  }
  return f;
}

void writeMarkers(const std::vector<MarkerFrame>& frames, const std::string& path, const MarkerExportOptions& options) {
  write(fromMarkerFrames(frames, options), path);
}

std::vector<MarkerFrame> toMarkerFrames(const File& file) {
  struct Column {
    std::uint32_t id;
    std::uint8_t colour = 0;
    bool head = false;
  };
  std::vector<Column> cols;
  for (std::size_t k = 0; k < file.labels.size(); ++k) {
    Column c{static_cast<std::uint32_t>(k)};
    if (k < file.descriptions.size()) {
      std::istringstream d(file.descriptions[k]);
      std::string prefix, item;
      d >> prefix;
      if (prefix == kDescriptionPrefix) {
        while (d >> item) {
          const auto eq = item.find('=');
          if (eq == std::string::npos) continue;
          const std::string key = item.substr(0, eq);
          const long v = std::strtol(item.c_str() + eq + 1, nullptr, 10);
          if (key == "id")
            c.id = static_cast<std::uint32_t>(v);
          else if (key == "colour")
            c.colour = static_cast<std::uint8_t>(v);
          else if (key == "head")
            c.head = v != 0;
        }
      }
    }
    cols.push_back(c);
  }
  const double mm = file.point_units == "m" ? 1.0 : file.point_units == "cm" ? 0.01 : 0.001;
  const float unit = std::fabs(file.point_scale);
  std::vector<MarkerFrame> out;
  out.reserve(file.frames.size());
  for (std::size_t fr = 0; fr < file.frames.size(); ++fr) {
    MarkerFrame mf;
    mf.frame = static_cast<std::uint32_t>(file.first_frame + static_cast<int>(fr));
    mf.stamp = file.point_rate > 0.0 ? static_cast<double>(fr) / file.point_rate : 0.0;
    for (std::size_t k = 0; k < cols.size(); ++k) {
      const PointSample& s = file.frames[fr][k];
      MarkerState m;
      m.id = cols[k].id;
      m.name = file.labels[k];
      m.colour_class = cols[k].colour;
      m.head_marker = cols[k].head;
      if (!s.valid()) {
        m.status = MarkerStatus::Lost;
        ++mf.num_lost;
      } else {
        m.position = Eigen::Vector3d(s.x, s.y, s.z) * mm;
        if (s.residual == 0.0f) {
          m.status = MarkerStatus::Estimated;
          ++mf.num_estimated;
        } else {
          m.status = MarkerStatus::Tracked;
          const double steps = unit > 0.0f ? std::round(s.residual / unit) : 1.0;
          m.quality = static_cast<float>(std::clamp(1.0 - (steps - 1.0) / 254.0, 0.0, 1.0));
          m.views = s.camera_mask;
          ++mf.num_tracked;
        }
      }
      mf.markers.push_back(std::move(m));
    }
    out.push_back(std::move(mf));
  }
  return out;
}

}  // namespace c3d
}  // namespace core
}  // namespace mirror_mocap
