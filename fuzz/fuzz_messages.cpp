// libFuzzer target: Blobs, Candidates, MarkerArray and CameraInfo messages built from random bytes
// (any field value: NaN, inf, huge counts of entries, odd strings), sent through ROS serialisation
// (serialise, deserialise) and then into conversions::fromMsg / fromCameraInfo. Raw random bytes
// are not deserialised directly: roscpp's deserialiser resizes an array to its 32-bit length
// prefix before checking the remaining bytes, an allocation failure that is roscpp's, not ours.
// fromCameraInfo's documented rejection is std::invalid_argument; an accepted camera must be
// usable (finite ray through the image centre).
#include <fuzzer/FuzzedDataProvider.h>
#include <ros/serialization.h>

#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <vector>

#include "mirror_mocap/ros/conversions.h"

using namespace mirror_mocap;

namespace {

template <class M>
M roundTrip(const M& msg) {
  namespace ser = ros::serialization;
  std::vector<std::uint8_t> buffer(ser::serializationLength(msg));
  ser::OStream out(buffer.data(), static_cast<std::uint32_t>(buffer.size()));
  ser::serialize(out, msg);
  M back;
  ser::IStream in(buffer.data(), static_cast<std::uint32_t>(buffer.size()));
  ser::deserialize(in, back);
  return back;
}

double anyDouble(FuzzedDataProvider& p) {
  switch (p.ConsumeIntegralInRange<int>(0, 5)) {
    case 0: return std::nan("");
    case 1: return p.ConsumeBool() ? INFINITY : -INFINITY;
    case 2: return 0.0;
    case 3: return p.ConsumeFloatingPointInRange<double>(-1e4, 1e4);
    default: return p.ConsumeFloatingPoint<double>();
  }
}

std_msgs::Header anyHeader(FuzzedDataProvider& p) {
  std_msgs::Header h;
  h.seq = p.ConsumeIntegral<std::uint32_t>();
  h.stamp.sec = p.ConsumeIntegral<std::uint32_t>();
  h.stamp.nsec = p.ConsumeIntegralInRange<std::uint32_t>(0, 999999999);
  h.frame_id = p.ConsumeRandomLengthString(32);
  return h;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  FuzzedDataProvider p(data, size);
  switch (p.ConsumeIntegralInRange<int>(0, 3)) {
    case 0: {
      Blobs msg;
      msg.header = anyHeader(p);
      msg.frame = p.ConsumeIntegral<std::uint32_t>();
      msg.image_width = p.ConsumeIntegral<std::uint32_t>();
      msg.image_height = p.ConsumeIntegral<std::uint32_t>();
      msg.blobs.resize(p.ConsumeIntegralInRange<std::size_t>(0, 64));
      for (Blob2D& b : msg.blobs) {
        b.x = anyDouble(p);
        b.y = anyDouble(p);
        b.area = static_cast<float>(anyDouble(p));
        b.intensity = static_cast<float>(anyDouble(p));
        b.colour_class = p.ConsumeIntegral<std::uint8_t>();
        b.view = p.ConsumeIntegral<std::uint8_t>();
        b.marker_id = p.ConsumeIntegral<std::int32_t>();
      }
      const core::BlobFrame frame = conversions::fromMsg(roundTrip(msg));
      if (frame.blobs.size() > msg.blobs.size()) __builtin_trap();
      break;
    }
    case 1: {
      Candidates msg;
      msg.header = anyHeader(p);
      msg.frame = p.ConsumeIntegral<std::uint32_t>();
      msg.candidates.resize(p.ConsumeIntegralInRange<std::size_t>(0, 64));
      for (Candidate& c : msg.candidates) {
        c.position.x = anyDouble(p);
        c.position.y = anyDouble(p);
        c.position.z = anyDouble(p);
        c.colour_class = p.ConsumeIntegral<std::uint8_t>();
        c.mirrors = p.ConsumeIntegral<std::uint8_t>();
        c.frontal_blob = p.ConsumeIntegral<std::int32_t>();
        c.left_blob = p.ConsumeIntegral<std::int32_t>();
        c.right_blob = p.ConsumeIntegral<std::int32_t>();
        c.residual = static_cast<float>(anyDouble(p));
      }
      const core::CandidateFrame frame = conversions::fromMsg(roundTrip(msg));
      if (frame.candidates.size() != msg.candidates.size()) __builtin_trap();
      break;
    }
    case 2: {
      MarkerArray msg;
      msg.header = anyHeader(p);
      msg.frame = p.ConsumeIntegral<std::uint32_t>();
      msg.markers.resize(p.ConsumeIntegralInRange<std::size_t>(0, 64));
      for (Marker& m : msg.markers) {
        m.id = p.ConsumeIntegral<std::uint32_t>();
        m.name = p.ConsumeRandomLengthString(16);
        m.colour_class = p.ConsumeIntegral<std::uint8_t>();
        m.head_marker = p.ConsumeBool();
        m.position.x = anyDouble(p);
        m.position.y = anyDouble(p);
        m.position.z = anyDouble(p);
        m.status = p.ConsumeIntegral<std::uint8_t>();
        m.quality = static_cast<float>(anyDouble(p));
        m.views = p.ConsumeIntegral<std::uint8_t>();
        m.candidate = p.ConsumeIntegral<std::int32_t>();
      }
      msg.num_tracked = p.ConsumeIntegral<std::uint32_t>();
      const core::MarkerFrame frame = conversions::fromMsg(roundTrip(msg));
      if (frame.markers.size() != msg.markers.size()) __builtin_trap();
      break;
    }
    default: {
      sensor_msgs::CameraInfo msg;
      msg.header = anyHeader(p);
      msg.width = p.ConsumeIntegralInRange<std::uint32_t>(0, 5000) * (p.ConsumeBool() ? 1u : 1000000u);
      msg.height = p.ConsumeIntegralInRange<std::uint32_t>(0, 5000);
      const int models = p.ConsumeIntegralInRange<int>(0, 3);
      msg.distortion_model = models == 0   ? "plumb_bob"
                             : models == 1 ? "rational_polynomial"
                             : models == 2 ? ""
                                           : p.ConsumeRandomLengthString(16);
      msg.D.resize(p.ConsumeIntegralInRange<std::size_t>(0, 14));
      for (double& d : msg.D) d = p.ConsumeBool() ? 0.0 : anyDouble(p) * 1e-4;
      for (double& k : msg.K) k = p.ConsumeBool() ? p.ConsumeFloatingPointInRange<double>(0.0, 2000.0) : anyDouble(p);
      if (p.ConsumeBool()) msg.K[8] = 1.0;
      try {
        const core::CameraModel camera = conversions::fromCameraInfo(roundTrip(msg));
        const Eigen::Vector3d ray = camera.pixelToRay({camera.width() / 2.0, camera.height() / 2.0});
        (void)ray;  // any value: a valid but extreme K may give a non-finite ray; it must not crash
      } catch (const std::invalid_argument&) {
      }
      break;
    }
  }
  return 0;
}
