// ARKit blendshape names and the Live Link Face CSV (Epic's Live Link Face app export) in and out.
//
// Column order of the CSV: Timecode, BlendShapeCount, the 52 ARKit blendshapes in Unreal's
// EARFaceBlendShape order (kArkitNames: EyeBlinkLeft .. TongueOut), then HeadYaw, HeadPitch,
// HeadRoll, LeftEyeYaw, LeftEyePitch, LeftEyeRoll, RightEyeYaw, RightEyePitch, RightEyeRoll.
// Timecode "HH:MM:SS:FF.mmm" (frames FF at the clip's rate, mmm the fraction of a frame x 1000),
// counted from the clip's first stamp. Head angles in radians: (HeadPitch, HeadYaw, HeadRoll) =
// (rx, ry, rz) of the head rotation (camera <- head, relative to the neutral orientation) as the
// ZYX angles of core/rigid_transform.h, R = Rz(roll) Ry(yaw) Rx(pitch), right-handed about the
// head frame's axes (sim/face_model.h: x = the subject's left, y down, z away from the camera).
// The eye rotations are written as zeros (not measured).
//
// "Left" is the subject's left (ARKit's convention), as in the ICT model's "_L".
// Model names map to ARKit names by the ICT spelling (browDown_L -> BrowDownLeft, jawOpen ->
// JawOpen); ARKit's single BrowInnerUp and CheekPuff are the mean of a model's _L and _R shapes
// when it has them; TongueOut is 0 when the model has no tongue.
#pragma once

#include <Eigen/Core>

#include <array>
#include <string>
#include <vector>

namespace mirror_mocap {
namespace core {

constexpr int kNumArkitShapes = 52;
extern const std::array<const char*, kNumArkitShapes> kArkitNames;
constexpr int kNumLiveLinkExtras = 9;
extern const std::array<const char*, kNumLiveLinkExtras> kLiveLinkExtraNames;  // HeadYaw .. RightEyeRoll

// Maps a model's shape weights (names like the ICT's) to the 52 ARKit weights, and back.
class ArkitMapping {
 public:
  explicit ArkitMapping(const std::vector<std::string>& model_names);
  std::array<double, kNumArkitShapes> toArkit(const std::vector<double>& model_weights) const;
  // Model weights from ARKit weights (a single BrowInnerUp/CheekPuff sets both sides).
  std::vector<double> fromArkit(const std::array<double, kNumArkitShapes>& arkit) const;
  // ARKit shapes the model has no shape for (e.g. TongueOut for the ICT face).
  std::vector<std::string> missing() const;

 private:
  int num_model_ = 0;
  std::array<std::vector<int>, kNumArkitShapes> sources_;  // model shapes per ARKit shape
};

// ARKit name of a model shape name ("mouthSmile_L" -> "MouthSmileLeft"); "" if it has none.
std::string arkitNameOf(const std::string& model_name);

// (HeadYaw, HeadPitch, HeadRoll), radians, of a head rotation relative to the neutral one.
Eigen::Vector3d headYawPitchRoll(const Eigen::Matrix3d& rotation_from_neutral);

struct LiveLinkFrame {
  double time = 0.0;  // seconds from the first frame
  std::array<double, kNumArkitShapes> weights{};
  Eigen::Vector3d head_yaw_pitch_roll = Eigen::Vector3d::Zero();  // radians
};

std::string liveLinkTimecode(double seconds, double fps);
// Throws std::runtime_error when the file cannot be written.
void writeLiveLinkFaceCsv(const std::string& path, const std::vector<LiveLinkFrame>& frames, double fps);
// One JSON object: {"fps": F, "names": [52 names], "frames": [{"time": t, "timecode": "...",
// "weights": [52], "head_yaw_pitch_roll": [3]}, ...]}.
void writeBlendshapeJson(const std::string& path, const std::vector<LiveLinkFrame>& frames, double fps);
// Reads a Live Link Face CSV (columns found by name; missing shapes 0). Times from the timecodes
// at `fps`, relative to the first row. Throws std::runtime_error naming the file and line.
std::vector<LiveLinkFrame> readLiveLinkFaceCsv(const std::string& path, double fps);

}  // namespace core
}  // namespace mirror_mocap
