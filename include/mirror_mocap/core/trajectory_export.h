// Text exports of tracked marker trajectories: CSV (one row a frame, metres) and TRC (the
// Motion Analysis / OpenSim trajectory format, millimetres). C3D is in c3d.h.
//
// CSV: a '#' comment line, then the header
//   frame,time_s,<name>_x,<name>_y,<name>_z,<name>_status,...
// then one row a frame: the frame number, the frame's stamp (seconds, as on the topic), and per
// marker x,y,z in metres (the frame of the MarkerArray: the head frame for the pipeline's output)
// and status (tracked / estimated / lost). LOST markers have empty coordinates.
//
// TRC (tab separated, PathFileType 4): header lines with DataRate, NumFrames, NumMarkers, Units mm,
// then Frame#, Time (s from the first frame) and X/Y/Z per marker in mm. TRC has no status column:
// ESTIMATED markers are written as positions, LOST markers as empty fields (OpenSim reads them as
// missing).
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "mirror_mocap/core/types.h"

namespace mirror_mocap {
namespace core {

struct MarkerColumn {
  std::uint32_t id = 0;
  std::string name;  // the marker's name, or m<id> when it has none
  std::uint8_t colour_class = 0;
  bool head_marker = false;
};

// The markers of a clip as columns: every id seen in any frame, in increasing id order.
struct MarkerColumns {
  std::vector<MarkerColumn> columns;
  int indexOf(std::uint32_t id) const;  // -1 when absent

 private:
  friend MarkerColumns markerColumns(const std::vector<MarkerFrame>& frames);
  std::vector<std::uint32_t> sorted_ids_;
};
MarkerColumns markerColumns(const std::vector<MarkerFrame>& frames);

// The frames' indices in stamp order, the order every export writes them in (a clip's frames may
// arrive in another: a bag whose record time jumps back). Stable: frames with equal stamps keep
// their order and each is written (one row each); frames with a NaN stamp come last.
std::vector<std::size_t> stampOrder(const std::vector<MarkerFrame>& frames);

// Median spacing of the stamps (in stamp order) as a rate in Hz; 0 when fewer than two distinct
// stamps.
double estimateRate(const std::vector<MarkerFrame>& frames);

const char* statusName(MarkerStatus status);

// Both write the frames in stamp order (stampOrder) and throw WriteError (a std::runtime_error)
// naming the file and the reason when it cannot be written.
void writeCsv(const std::vector<MarkerFrame>& frames, const std::string& path);
// rate_hz 0: estimated from the stamps (and 1 Hz when a single frame is written). header_name: the
// file name in the TRC header (default: the name of `path`; a file written under a temporary name
// gives the name it will have).
void writeTrc(const std::vector<MarkerFrame>& frames, const std::string& path, double rate_hz = 0.0,
              const std::string& header_name = "");

}  // namespace core
}  // namespace mirror_mocap
