// C3D reader against the real vendor files (values checked by decoding bytes at explicit offsets
// here, independently of the reader), and writer round trips in every storage format.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "mirror_mocap/core/c3d.h"

using namespace mirror_mocap::core;

namespace {

const std::string kSamples = std::string(MIRROR_MOCAP_TEST_DATA_DIR) + "/c3d_samples/";

// The file's bytes; empty when it cannot be read (the tests assert on that before indexing).
std::vector<std::uint8_t> slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::vector<std::uint8_t>((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

std::uint16_t le16(const std::vector<std::uint8_t>& b, std::size_t off) {
  return static_cast<std::uint16_t>(b.at(off) | (b.at(off + 1) << 8));
}
float le32f(const std::vector<std::uint8_t>& b, std::size_t off) {
  std::uint32_t u = static_cast<std::uint32_t>(b.at(off)) | (static_cast<std::uint32_t>(b.at(off + 1)) << 8) |
                    (static_cast<std::uint32_t>(b.at(off + 2)) << 16) | (static_cast<std::uint32_t>(b.at(off + 3)) << 24);
  float f;
  std::memcpy(&f, &u, 4);
  return f;
}

std::string tmpPath(const std::string& name) { return ::testing::TempDir() + "/mirror_mocap_" + name; }

void expectSameFile(const c3d::File& a, const c3d::File& b) {
  EXPECT_EQ(a.processor, b.processor);
  EXPECT_EQ(a.point_scale, b.point_scale);
  EXPECT_EQ(a.point_rate, b.point_rate);
  EXPECT_EQ(a.point_units, b.point_units);
  EXPECT_EQ(a.first_frame, b.first_frame);
  EXPECT_EQ(a.labels, b.labels);
  EXPECT_EQ(a.descriptions, b.descriptions);
  EXPECT_EQ(a.analog_labels, b.analog_labels);
  EXPECT_EQ(a.analog_samples_per_frame, b.analog_samples_per_frame);
  EXPECT_EQ(a.analog_rate, b.analog_rate);
  ASSERT_EQ(a.frames.size(), b.frames.size());
  int mismatches = 0;
  for (std::size_t f = 0; f < a.frames.size(); ++f) {
    ASSERT_EQ(a.frames[f].size(), b.frames[f].size());
    for (std::size_t p = 0; p < a.frames[f].size(); ++p) {
      const c3d::PointSample &s = a.frames[f][p], &t = b.frames[f][p];
      if (s.x != t.x || s.y != t.y || s.z != t.z || s.residual != t.residual || s.camera_mask != t.camera_mask) {
        if (++mismatches < 5)
          ADD_FAILURE() << "frame " << f << " point " << p << ": (" << s.x << "," << s.y << "," << s.z << " r" << s.residual
                        << " m" << int(s.camera_mask) << ") vs (" << t.x << "," << t.y << "," << t.z << " r" << t.residual << " m"
                        << int(t.camera_mask) << ")";
      }
    }
  }
  EXPECT_EQ(mismatches, 0);
  EXPECT_EQ(a.analog, b.analog);
}

}  // namespace

TEST(C3dRead, ViconRealFile) {
  const std::string path = kSamples + "Vicon.c3d";
  const std::vector<std::uint8_t> raw = slurp(path);
  ASSERT_FALSE(raw.empty()) << "cannot read " << path;
  const c3d::File f = c3d::read(path);

  // test/data/c3d_samples/README.txt: 51 points, 580 frames, 100 Hz; Intel floats.
  EXPECT_EQ(f.processor, c3d::Processor::Intel);
  ASSERT_EQ(f.pointCount(), 51);  // ASSERT: the samples below are indexed
  ASSERT_EQ(f.frameCount(), 580);
  EXPECT_EQ(f.first_frame, 1);
  EXPECT_EQ(f.lastFrame(), 580);
  EXPECT_DOUBLE_EQ(f.point_rate, 100.0);
  EXPECT_LT(f.point_scale, 0.0f);
  EXPECT_EQ(f.point_units, "mm");
  // The same figures straight from the header words (bytes 2, 6, 8) and the float at byte 20.
  EXPECT_EQ(le16(raw, 2), 51);
  EXPECT_EQ(le16(raw, 8) - le16(raw, 6) + 1, f.frameCount());
  EXPECT_EQ(le32f(raw, 20), 100.0f);

  ASSERT_EQ(f.labels.size(), 51u);
  EXPECT_EQ(f.labels[0], "boite:gauche_ext");
  EXPECT_EQ(f.labels[1], "boite:gauche_int");
  EXPECT_EQ(f.analogChannels(), 38);
  EXPECT_EQ(f.analog_samples_per_frame, 20);
  EXPECT_DOUBLE_EQ(f.analog_rate, 2000.0);
  ASSERT_NE(f.findParameter("MANUFACTURER", "COMPANY"), nullptr);
  EXPECT_EQ(f.findParameter("MANUFACTURER", "COMPANY")->strings().at(0), "Vicon");

  // Data start block (word 9) and frame size: 51 points x 4 floats + 760 analog floats.
  const std::size_t data = (le16(raw, 16) - 1) * 512u;
  ASSERT_EQ(data, 28u * 512u);
  const std::size_t frame_bytes = 51 * 16 + 760 * 4;
  EXPECT_EQ(data + 580 * frame_bytes, raw.size());
  for (std::size_t fr : {std::size_t(0), std::size_t(1), std::size_t(579)}) {
    for (std::size_t p : {std::size_t(0), std::size_t(3), std::size_t(50)}) {
      const std::size_t off = data + fr * frame_bytes + p * 16;
      const c3d::PointSample& s = f.frames[fr][p];
      EXPECT_EQ(s.x, le32f(raw, off)) << fr << "/" << p;
      EXPECT_EQ(s.y, le32f(raw, off + 4)) << fr << "/" << p;
      EXPECT_EQ(s.z, le32f(raw, off + 8)) << fr << "/" << p;
      EXPECT_EQ(s.valid(), le32f(raw, off + 12) >= 0.0f) << fr << "/" << p;
    }
  }
  // First-frame coordinates (mm) as decoded once by hand.
  EXPECT_NEAR(f.frames[0][0].x, 44.1628, 1e-3);
  EXPECT_NEAR(f.frames[0][0].y, -276.8619, 1e-3);
  EXPECT_NEAR(f.frames[0][0].z, 675.6968, 1e-3);
  EXPECT_NEAR(f.frames[0][3].x, -105.0027, 1e-3);
  EXPECT_NEAR(f.frames[1][0].x, 44.1667, 1e-3);  // second frame: the analog block was skipped right
  // First analog value of frame 0 follows the points.
  EXPECT_EQ(f.analog.at(0), le32f(raw, data + 51 * 16));
  EXPECT_EQ(f.analog.size(), 580u * 760u);

  int invalid = 0;
  for (const auto& frame : f.frames)
    for (const auto& s : frame) invalid += s.valid() ? 0 : 1;
  EXPECT_EQ(invalid, 305);  // counted from the raw residual floats
}

TEST(C3dRead, QualisysRealFile) {
  const std::string path = kSamples + "Qualisys.c3d";
  const std::vector<std::uint8_t> raw = slurp(path);
  ASSERT_FALSE(raw.empty()) << "cannot read " << path;
  const c3d::File f = c3d::read(path);

  ASSERT_EQ(f.pointCount(), 55);  // ASSERT: the samples below are indexed
  ASSERT_EQ(f.frameCount(), 340);
  EXPECT_EQ(f.first_frame, 705);  // a cropped trial
  EXPECT_EQ(f.lastFrame(), 1044);
  EXPECT_DOUBLE_EQ(f.point_rate, 200.0);
  EXPECT_EQ(le16(raw, 6), 705);
  EXPECT_EQ(le16(raw, 8), 1044);
  EXPECT_EQ(le32f(raw, 20), 200.0f);
  ASSERT_EQ(f.labels.size(), 55u);
  EXPECT_EQ(f.labels[0], "L_IAS");
  EXPECT_EQ(f.labels[4], "SNJ");
  EXPECT_EQ(f.analogChannels(), 69);
  EXPECT_EQ(f.analog_samples_per_frame, 10);

  const std::size_t data = (le16(raw, 16) - 1) * 512u;
  const std::size_t frame_bytes = 55 * 16 + 690 * 4;
  for (std::size_t fr : {std::size_t(0), std::size_t(1), std::size_t(339)}) {
    const std::size_t off = data + fr * frame_bytes;
    EXPECT_EQ(f.frames[fr][0].x, le32f(raw, off));
    EXPECT_EQ(f.frames[fr][54].z, le32f(raw, off + 54 * 16 + 8));
  }
  EXPECT_NEAR(f.frames[0][0].x, -220.1226, 1e-3);
  EXPECT_NEAR(f.frames[0][0].y, 306.4248, 1e-3);
  EXPECT_NEAR(f.frames[0][0].z, 846.3361, 1e-3);
  // Residual word 19: 19 x |POINT:SCALE| mm, no camera mask.
  EXPECT_EQ(le32f(raw, data + 12), 19.0f);
  EXPECT_NEAR(f.frames[0][0].residual, 19 * 0.0762323, 1e-4);
  EXPECT_EQ(f.frames[0][0].camera_mask, 0);
  EXPECT_NEAR(f.frames[1][0].x, -212.4696, 1e-3);
}

TEST(C3dWrite, RewrittenRealFilesReadBackTheSame) {
  for (const char* name : {"Vicon.c3d", "Qualisys.c3d"}) {
    SCOPED_TRACE(name);
    const c3d::File original = c3d::read(kSamples + name);
    const std::string out = tmpPath(std::string("rewrite_") + name);
    c3d::write(original, out);
    const c3d::File back = c3d::read(out);
    expectSameFile(original, back);
    // Parameters the writer does not own are carried over.
    ASSERT_NE(back.findParameter("MANUFACTURER", "COMPANY"), nullptr);
    EXPECT_EQ(back.findParameter("MANUFACTURER", "COMPANY")->strings(),
              original.findParameter("MANUFACTURER", "COMPANY")->strings());
    std::remove(out.c_str());
  }
}

namespace {

// A small synthetic file exercising invalid samples, residuals, camera masks and analog data.
c3d::File syntheticFile(float scale, c3d::Processor processor, int num_points) {
  c3d::File f;
  f.processor = processor;
  f.point_scale = scale;
  f.point_rate = 60.0;
  f.first_frame = 3;
  f.max_interpolation_gap = 5;
  for (int p = 0; p < num_points; ++p) f.labels.push_back("P" + std::to_string(p));
  f.analog_labels = {"a0", "a1"};
  f.analog_samples_per_frame = 3;
  f.analog_rate = 180.0;
  const float unit = std::fabs(scale);
  for (int fr = 0; fr < 7; ++fr) {
    std::vector<c3d::PointSample> row(static_cast<std::size_t>(num_points));
    for (int p = 0; p < num_points; ++p) {
      c3d::PointSample& s = row[static_cast<std::size_t>(p)];
      // Multiples of the scale so that integer storage is exact.
      s.x = static_cast<float>(100 * p + fr) * unit;
      s.y = static_cast<float>(-50 * p - 3 * fr) * unit;
      s.z = static_cast<float>(2000 + p) * unit;
      s.residual = static_cast<float>((p + fr) % 200) * unit;
      s.camera_mask = static_cast<std::uint8_t>((p * 7 + fr) & 0x7f);
      if ((p + fr) % 5 == 0) s = c3d::PointSample{};  // invalid: zero coordinates, residual -1
    }
    f.frames.push_back(row);
    for (int k = 0; k < 6; ++k) f.analog.push_back(static_cast<float>(fr * 10 + k - 20));
  }
  return f;
}

}  // namespace

TEST(C3dWrite, RoundTripEveryStorageFormat) {
  struct Case {
    float scale;
    c3d::Processor processor;
  };
  for (const Case& c : {Case{-0.01f, c3d::Processor::Intel}, Case{0.1f, c3d::Processor::Intel}, Case{-0.5f, c3d::Processor::Dec},
                        Case{0.25f, c3d::Processor::Dec}, Case{-0.01f, c3d::Processor::Mips}, Case{0.1f, c3d::Processor::Mips}}) {
    SCOPED_TRACE("scale " + std::to_string(c.scale) + " processor " + std::to_string(int(c.processor)));
    const c3d::File f = syntheticFile(c.scale, c.processor, 300);  // > 255 labels: LABELS2 needed
    const std::vector<std::uint8_t> bytes = c3d::writeToBuffer(f);
    EXPECT_EQ(bytes.size() % 512, 0u);
    const c3d::File back = c3d::readFromBuffer(bytes);
    expectSameFile(f, back);
    EXPECT_EQ(back.max_interpolation_gap, 5);
    ASSERT_NE(back.findParameter("POINT", "LABELS2"), nullptr);
    EXPECT_EQ(back.findParameter("POINT", "LABELS2")->strings().size(), 300u - 255u);
    EXPECT_FALSE(back.frames[0][0].valid());
    EXPECT_TRUE(back.frames[0][1].valid());
  }
}

TEST(C3dWrite, FloatEncodingsByteByByte) {
  c3d::File f = syntheticFile(-0.01f, c3d::Processor::Intel, 2);
  f.point_rate = 1.0;
  std::vector<std::uint8_t> intel = c3d::writeToBuffer(f);
  // IEEE 1.0f little-endian at byte 20 (header words 11-12).
  EXPECT_EQ(std::vector<std::uint8_t>(intel.begin() + 20, intel.begin() + 24), (std::vector<std::uint8_t>{0, 0, 0x80, 0x3f}));
  EXPECT_EQ(intel[512 + 3], 84);
  f.processor = c3d::Processor::Dec;
  std::vector<std::uint8_t> dec = c3d::writeToBuffer(f);
  // VAX F 1.0 is the word 0x4080 followed by 0x0000.
  EXPECT_EQ(std::vector<std::uint8_t>(dec.begin() + 20, dec.begin() + 24), (std::vector<std::uint8_t>{0x80, 0x40, 0, 0}));
  EXPECT_EQ(dec[512 + 3], 85);
  f.processor = c3d::Processor::Mips;
  std::vector<std::uint8_t> mips = c3d::writeToBuffer(f);
  EXPECT_EQ(std::vector<std::uint8_t>(mips.begin() + 20, mips.begin() + 24), (std::vector<std::uint8_t>{0x3f, 0x80, 0, 0}));
  EXPECT_EQ(mips[2], 0);  // big-endian point count 2
  EXPECT_EQ(mips[3], 2);
  // A DEC value decoded by the reader: -0.5 scale stored as VAX F.
  f.processor = c3d::Processor::Dec;
  f.point_scale = -0.5f;
  dec = c3d::writeToBuffer(f);
  // -0.5 = -(0.1b x 2^0): sign 1, exponent 128, zero mantissa -> word 0xC000.
  EXPECT_EQ(std::vector<std::uint8_t>(dec.begin() + 12, dec.begin() + 16), (std::vector<std::uint8_t>{0x00, 0xC0, 0, 0}));
  EXPECT_EQ(c3d::readFromBuffer(dec).point_scale, -0.5f);
}

TEST(C3dWrite, MarkersRoundTripWithStatus) {
  std::vector<MarkerFrame> frames;
  for (int fr = 0; fr < 5; ++fr) {
    MarkerFrame mf;
    mf.frame = static_cast<std::uint32_t>(fr);
    mf.stamp = 10.0 + fr / 30.0;
    for (std::uint32_t id : {7u, 2u, 11u}) {
      MarkerState m;
      m.id = id;
      m.name = "mk" + std::to_string(id);
      m.colour_class = static_cast<std::uint8_t>(id % 4);
      m.head_marker = id == 11;
      m.position = Eigen::Vector3d(0.01 * id, -0.02 + 0.001 * fr, 0.5);
      m.status = MarkerStatus::Tracked;
      m.quality = 0.5f;
      m.views = 0b011;
      if (id == 2 && fr == 1) m.status = MarkerStatus::Estimated;
      if (id == 7 && fr >= 3) {
        m.status = MarkerStatus::Lost;
        m.position.setConstant(std::nan(""));
      }
      mf.markers.push_back(m);
    }
    frames.push_back(mf);
  }
  const c3d::File f = c3d::fromMarkerFrames(frames);
  EXPECT_NEAR(f.point_rate, 30.0, 1e-6);
  ASSERT_EQ(f.labels, (std::vector<std::string>{"mk2", "mk7", "mk11"}));  // by id
  const std::string path = tmpPath("markers.c3d");
  c3d::writeMarkers(frames, path);
  const c3d::File file = c3d::read(path);
  std::remove(path.c_str());
  // Millimetres in the file; LOST: residual -1 with zero coordinates; ESTIMATED: residual 0.
  EXPECT_NEAR(file.frames[0][0].y, -20.0, 1e-4);
  EXPECT_EQ(file.frames[3][1].residual, -1.0f);
  EXPECT_EQ(file.frames[3][1].x, 0.0f);
  EXPECT_EQ(file.frames[1][0].residual, 0.0f);
  EXPECT_GT(file.frames[0][0].residual, 0.0f);
  EXPECT_EQ(file.frames[0][0].camera_mask, 0b011);

  const std::vector<MarkerFrame> back = c3d::toMarkerFrames(file);
  ASSERT_EQ(back.size(), 5u);
  for (std::size_t fr = 0; fr < 5; ++fr) {
    ASSERT_EQ(back[fr].markers.size(), 3u);
    for (const MarkerState& m : back[fr].markers) {
      const MarkerState* orig = nullptr;
      for (const MarkerState& o : frames[fr].markers)
        if (o.id == m.id) orig = &o;
      ASSERT_NE(orig, nullptr) << "id " << m.id;
      EXPECT_EQ(m.name, orig->name);
      EXPECT_EQ(m.status, orig->status) << "frame " << fr << " id " << m.id;
      EXPECT_EQ(m.colour_class, orig->colour_class);
      EXPECT_EQ(m.head_marker, orig->head_marker);
      if (m.status != MarkerStatus::Lost) {
        EXPECT_LT((m.position - orig->position).norm(), 1e-7);
      } else {
        EXPECT_FALSE(m.position.allFinite());
      }
      if (m.status == MarkerStatus::Tracked) {
        EXPECT_NEAR(m.quality, 0.5f, 1.0f / 254.0f);
        EXPECT_EQ(m.views, 0b011);
      }
    }
  }
  EXPECT_EQ(back[3].num_lost, 1u);
  EXPECT_EQ(back[1].num_estimated, 1u);
}

TEST(C3dRead, BadFilesThrowWithTheReason) {
  EXPECT_THROW(c3d::read("/nonexistent/file.c3d"), c3d::Error);
  std::vector<std::uint8_t> bytes = slurp(kSamples + "Qualisys.c3d");
  // The cuts below need more than the header and parameter blocks of the real file.
  ASSERT_GT(bytes.size(), 100000u) << "cannot read " << kSamples << "Qualisys.c3d";
  std::vector<std::uint8_t> truncated(bytes.begin(), bytes.begin() + 100000);
  try {
    c3d::readFromBuffer(truncated, "cut.c3d");
    ADD_FAILURE() << "a truncated file was accepted";
  } catch (const c3d::Error& e) {
    EXPECT_NE(std::string(e.what()).find("truncated"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("cut.c3d"), std::string::npos) << e.what();
  }
  std::vector<std::uint8_t> bad = bytes;
  bad[1] = 0x12;
  EXPECT_THROW(c3d::readFromBuffer(bad), c3d::Error);
  bad = bytes;
  bad[512 + 3] = 99;  // processor type
  EXPECT_THROW(c3d::readFromBuffer(bad), c3d::Error);
  EXPECT_THROW(c3d::readFromBuffer(std::vector<std::uint8_t>(10, 0)), c3d::Error);
}
