#include "mirror_mocap/core/head_pose_facial_index.h"

#include <algorithm>
#include <limits>
#include <numeric>
#include <tuple>

namespace mirror_mocap {
namespace core {

FacialCandidateIndex::FacialCandidateIndex(const std::vector<std::uint8_t>& colours) {
  slot_.fill(-1);
  for (const std::uint8_t c : colours)
    if (slot_[c] < 0) slot_[c] = static_cast<std::int16_t>(slots_++);
}

void FacialCandidateIndex::build(const CandidateFrame& frame, double cell) {
  frame_ = &frame;
  inv_cell_ = 1.0 / cell;
  const std::size_t m = frame.candidates.size();
  // Cell coordinates as CandidateGrid computes them, so that a lookup meets the same cells.
  candidate_items_.resize(m);
  candidate_xy_.resize(m);
  std::size_t count = 0;
  std::int64_t min_x = std::numeric_limits<std::int64_t>::max(), min_y = min_x;
  std::int64_t max_x = std::numeric_limits<std::int64_t>::min(), max_y = max_x;
  for (std::size_t c = 0; c < m; ++c) {
    const Candidate& cand = frame.candidates[c];
    if (slot_[cand.colour_class] < 0) continue;
    const Eigen::Vector3d& p = cand.position;
    if (!p.allFinite() || (p * inv_cell_).hasNaN()) continue;  // never found
    const std::int64_t x = CandidateGrid::cellIndex(p.x() * inv_cell_), y = CandidateGrid::cellIndex(p.y() * inv_cell_);
    candidate_items_[count] = {p, CandidateGrid::cellIndex(p.z() * inv_cell_), static_cast<std::uint32_t>(c), 0};
    candidate_xy_[count] = {x, y};
    ++count;
    min_x = std::min(min_x, x);
    max_x = std::max(max_x, x);
    min_y = std::min(min_y, y);
    max_y = std::max(max_y, y);
  }
  candidate_items_.resize(count);
  if (count == 0) {
    dense_ = true;
    min_x_ = min_y_ = 1;
    max_x_ = max_y_ = width_ = height_ = 0;
    return;
  }
  // Columns are cleared on every frame: a frame whose candidates spread over many more of them
  // than there are candidates (far ghosts) is answered by the grid.
  const std::int64_t max_columns = 16 * static_cast<std::int64_t>(m) + 4096;
  const std::int64_t width = max_x - min_x + 1, height = max_y - min_y + 1;  // (at most 2^53 each)
  dense_ = width <= max_columns && height <= max_columns && width * height * slots_ <= max_columns;
  if (!dense_) {
    grid_.build(frame, cell);
    return;
  }
  min_x_ = min_x;
  max_x_ = max_x;
  min_y_ = min_y;
  max_y_ = max_y;
  width_ = width;
  height_ = height;
  column_start_.assign(static_cast<std::size_t>(width * height * slots_) + 1, 0);
  candidate_column_.resize(count);
  for (std::size_t i = 0; i < count; ++i) {
    Item& item = candidate_items_[i];
    item.x = static_cast<std::uint32_t>(candidate_xy_[i][0] - min_x_);
    const int slot = slot_[frame.candidates[item.candidate].colour_class];
    candidate_column_[i] = static_cast<std::size_t>((slot * height_ + (candidate_xy_[i][1] - min_y_)) * width_ + item.x);
    ++column_start_[candidate_column_[i] + 1];
  }
  std::partial_sum(column_start_.begin(), column_start_.end(), column_start_.begin());
  items_.resize(count);
  fill_.assign(column_start_.begin(), column_start_.end() - 1);
  for (std::size_t i = 0; i < count; ++i) items_[fill_[candidate_column_[i]]++] = candidate_items_[i];
}

template <typename Visit>
bool FacialCandidateIndex::forEachNear(const Eigen::Vector3d& p, double radius, int slot, Visit&& visit) const {
  const double from_x = (p.x() - radius) * inv_cell_, to_x = (p.x() + radius) * inv_cell_;
  const double from_y = (p.y() - radius) * inv_cell_, to_y = (p.y() + radius) * inv_cell_;
  const double from_z = (p.z() - radius) * inv_cell_, to_z = (p.z() + radius) * inv_cell_;
  if (!(from_x <= to_x && from_y <= to_y && from_z <= to_z)) return false;  // NaN, or a negative radius
  const std::int64_t lo_x = std::max(CandidateGrid::cellIndex(from_x), min_x_);
  const std::int64_t hi_x = std::min(CandidateGrid::cellIndex(to_x), max_x_);
  const std::int64_t lo_y = std::max(CandidateGrid::cellIndex(from_y), min_y_);
  const std::int64_t hi_y = std::min(CandidateGrid::cellIndex(to_y), max_y_);
  if (lo_x > hi_x || lo_y > hi_y) return false;
  const std::int64_t lo_z = CandidateGrid::cellIndex(from_z), hi_z = CandidateGrid::cellIndex(to_z);
  // z in lo_z..hi_z as one comparison (hi_z - lo_z >= 0: no overflow within +-2^52 cells).
  const std::uint64_t z_span = static_cast<std::uint64_t>(hi_z - lo_z);
  // The columns of one y next to each other: one run of items from lo_x to hi_x.
  for (std::int64_t y = lo_y; y <= hi_y; ++y) {
    const std::int64_t row = (slot * height_ + (y - min_y_)) * width_ - min_x_;
    const std::uint32_t end = column_start_[static_cast<std::size_t>(row + hi_x + 1)];
    for (std::uint32_t k = column_start_[static_cast<std::size_t>(row + lo_x)]; k < end; ++k) {
      const Item& item = items_[k];
      if (visit(item, y, static_cast<std::uint64_t>(item.z - lo_z) <= z_span)) return true;
    }
  }
  return false;
}

int FacialCandidateIndex::nearest(const Eigen::Vector3d& p, double radius, std::uint8_t colour) const {
  double best = radius * radius;
  int nearest = -1;
  if (!dense_) {
    grid_.forEachNear(p, radius, colour, [&](std::uint32_t c) {
      const double d2 = (frame_->candidates[c].position - p).squaredNorm();
      if (d2 <= best) {
        best = d2;
        nearest = static_cast<int>(c);
      }
    });
    return nearest;
  }
  const int slot = slot_[colour];
  if (slot < 0) return -1;
  // Of equally near candidates, the one the grid visits last: the last in cell order (x, y, z),
  // then candidate order.
  std::tuple<std::uint32_t, std::int64_t, std::int64_t, std::uint32_t> best_key;
  forEachNear(p, radius, slot, [&](const Item& item, std::int64_t y, bool in_cells) {
    const double d2 = (item.position - p).squaredNorm();
    // (One branch, rarely taken: most items are farther.)
    if (in_cells & (d2 <= best)) {
      const auto key = std::make_tuple(item.x, y, item.z, item.candidate);
      if (d2 < best || nearest < 0 || key > best_key) {
        best = d2;
        nearest = static_cast<int>(item.candidate);
        best_key = key;
      }
    }
    return false;
  });
  return nearest;
}

bool FacialCandidateIndex::anyWithin(const Eigen::Vector3d& p, double radius, std::uint8_t colour) const {
  const double r2 = radius * radius;
  if (!dense_) {
    bool found = false;
    grid_.forEachNear(p, radius, colour, [&](std::uint32_t c) {
      if (!found && (frame_->candidates[c].position - p).squaredNorm() <= r2) found = true;
    });
    return found;
  }
  const int slot = slot_[colour];
  if (slot < 0) return false;
  return forEachNear(p, radius, slot, [&](const Item& item, std::int64_t, bool in_cells) {
    return in_cells & ((item.position - p).squaredNorm() <= r2);
  });
}

}  // namespace core
}  // namespace mirror_mocap
