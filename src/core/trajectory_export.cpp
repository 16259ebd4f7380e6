#include "mirror_mocap/core/trajectory_export.h"

#include "mirror_mocap/core/output_files.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <numeric>
#include <stdexcept>

namespace mirror_mocap {
namespace core {

namespace {

std::string columnName(const MarkerState& m) {
  std::string name = m.name.empty() ? "m" + std::to_string(m.id) : m.name;
  // Separators of either format must not appear inside a name.
  for (char& c : name)
    if (c == ',' || c == '\t' || c == '\n' || c == '\r' || c == ' ') c = '_';
  return name;
}

// Fixed-precision number without locale surprises.
std::string fmt(double v, int decimals) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
  return buf;
}

// Markers of one frame by column; nullptr where the frame lacks the marker.
std::vector<const MarkerState*> byColumn(const MarkerFrame& f, const MarkerColumns& cols) {
  std::vector<const MarkerState*> row(cols.columns.size(), nullptr);
  for (const MarkerState& m : f.markers) {
    const int c = cols.indexOf(m.id);
    if (c >= 0) row[static_cast<std::size_t>(c)] = &m;
  }
  return row;
}

bool hasPosition(const MarkerState* m) { return m && m->status != MarkerStatus::Lost && m->position.allFinite(); }

}  // namespace

int MarkerColumns::indexOf(std::uint32_t id) const {
  const auto it = std::lower_bound(sorted_ids_.begin(), sorted_ids_.end(), id);
  if (it == sorted_ids_.end() || *it != id) return -1;
  return static_cast<int>(it - sorted_ids_.begin());
}

MarkerColumns markerColumns(const std::vector<MarkerFrame>& frames) {
  std::map<std::uint32_t, MarkerColumn> by_id;
  for (const MarkerFrame& f : frames)
    for (const MarkerState& m : f.markers)
      if (by_id.find(m.id) == by_id.end()) by_id[m.id] = MarkerColumn{m.id, columnName(m), m.colour_class, m.head_marker};
  MarkerColumns out;
  for (const auto& kv : by_id) {
    out.sorted_ids_.push_back(kv.first);
    out.columns.push_back(kv.second);
  }
  return out;
}

std::vector<std::size_t> stampOrder(const std::vector<MarkerFrame>& frames) {
  std::vector<std::size_t> order(frames.size());
  std::iota(order.begin(), order.end(), 0);
  auto before = [&](std::size_t a, std::size_t b) {
    const double sa = frames[a].stamp, sb = frames[b].stamp;
    if (std::isnan(sa) || std::isnan(sb)) return !std::isnan(sa) && std::isnan(sb);  // NaN last
    return sa < sb;
  };
  if (!std::is_sorted(order.begin(), order.end(), before)) std::stable_sort(order.begin(), order.end(), before);
  return order;
}

double estimateRate(const std::vector<MarkerFrame>& frames) {
  const std::vector<std::size_t> order = stampOrder(frames);
  std::vector<double> dt;
  for (std::size_t k = 1; k < order.size(); ++k) {
    const double d = frames[order[k]].stamp - frames[order[k - 1]].stamp;
    if (d > 0.0) dt.push_back(d);
  }
  if (dt.empty()) return 0.0;
  std::nth_element(dt.begin(), dt.begin() + static_cast<long>(dt.size() / 2), dt.end());
  return 1.0 / dt[dt.size() / 2];
}

const char* statusName(MarkerStatus status) {
  switch (status) {
    case MarkerStatus::Tracked: return "tracked";
    case MarkerStatus::Estimated: return "estimated";
    case MarkerStatus::Lost: return "lost";
  }
  return "lost";
}

void writeCsv(const std::vector<MarkerFrame>& frames, const std::string& path) {
  const MarkerColumns cols = markerColumns(frames);
  std::ofstream out = openForWriting(path, "CSV file");
  out << "# mirror_mocap marker trajectories: positions in metres in the MarkerArray frame; status "
         "tracked/estimated/lost; lost markers have empty coordinates\n";
  out << "frame,time_s";
  for (const MarkerColumn& c : cols.columns)
    out << ',' << c.name << "_x," << c.name << "_y," << c.name << "_z," << c.name << "_status";
  out << '\n';
  for (const std::size_t k : stampOrder(frames)) {
    const MarkerFrame& f = frames[k];
    out << f.frame << ',' << fmt(f.stamp, 6);
    for (const MarkerState* m : byColumn(f, cols)) {
      if (hasPosition(m))
        out << ',' << fmt(m->position.x(), 7) << ',' << fmt(m->position.y(), 7) << ',' << fmt(m->position.z(), 7);
      else
        out << ",,,";
      out << ',' << statusName(m ? m->status : MarkerStatus::Lost);
    }
    out << '\n';
  }
  closeWritten(out, path, "CSV file");
}

void writeTrc(const std::vector<MarkerFrame>& frames, const std::string& path, double rate_hz, const std::string& header_name) {
  const MarkerColumns cols = markerColumns(frames);
  double rate = rate_hz > 0.0 ? rate_hz : estimateRate(frames);
  if (!(rate > 0.0)) rate = 1.0;
  std::string file_name = header_name.empty() ? path : header_name;
  if (const auto slash = file_name.find_last_of('/'); slash != std::string::npos) file_name = file_name.substr(slash + 1);
  std::ofstream out = openForWriting(path, "TRC file");
  out << "PathFileType\t4\t(X/Y/Z)\t" << file_name << '\n';
  out << "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames\n";
  const std::vector<std::size_t> order = stampOrder(frames);
  const std::uint32_t first_frame = frames.empty() ? 1 : frames[order.front()].frame;
  out << fmt(rate, 6) << '\t' << fmt(rate, 6) << '\t' << frames.size() << '\t' << cols.columns.size() << "\tmm\t" << fmt(rate, 6)
      << '\t' << first_frame << '\t' << frames.size() << '\n';
  out << "Frame#\tTime";
  for (const MarkerColumn& c : cols.columns) out << '\t' << c.name << "\t\t";
  out << "\n\t";
  for (std::size_t k = 1; k <= cols.columns.size(); ++k) out << "\tX" << k << "\tY" << k << "\tZ" << k;
  out << "\n\n";
  const double t0 = frames.empty() ? 0.0 : frames[order.front()].stamp;
  for (std::size_t k = 0; k < order.size(); ++k) {
    const MarkerFrame& f = frames[order[k]];
    out << (k + 1) << '\t' << fmt(f.stamp - t0, 6);
    for (const MarkerState* m : byColumn(f, cols)) {
      if (hasPosition(m))
        out << '\t' << fmt(m->position.x() * 1000.0, 4) << '\t' << fmt(m->position.y() * 1000.0, 4) << '\t'
            << fmt(m->position.z() * 1000.0, 4);
      else
        out << "\t\t\t";
    }
    out << '\n';
  }
  closeWritten(out, path, "TRC file");
}

}  // namespace core
}  // namespace mirror_mocap
