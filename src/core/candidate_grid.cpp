#include "mirror_mocap/core/candidate_grid.h"

#include <algorithm>
#include <limits>
#include <numeric>

namespace mirror_mocap {
namespace core {

void CandidateGrid::build(const CandidateFrame& frame, double cell) {
  const std::size_t m = frame.candidates.size();
  std::uint32_t table = 64;
  while (table < 2 * m) table <<= 1;
  mask_ = table - 1;
  inv_cell_ = 1.0 / cell;
  cell_start_.assign(table + 1, 0);
  candidate_cell_.resize(m);
  candidate_items_.resize(m);
  for (int a = 0; a < 3; ++a) {
    occupied_min_[a] = std::numeric_limits<std::int64_t>::max();
    occupied_max_[a] = std::numeric_limits<std::int64_t>::min();
  }
  for (std::size_t c = 0; c < m; ++c) {
    const Candidate& cand = frame.candidates[c];
    const Eigen::Vector3d& p = cand.position;
    if (!p.allFinite() || (p * inv_cell_).hasNaN()) {
      candidate_cell_[c] = table;  // never found
      continue;
    }
    Item& item = candidate_items_[c];
    item = {cellIndex(p.x() * inv_cell_), cellIndex(p.y() * inv_cell_), cellIndex(p.z() * inv_cell_),
            static_cast<std::uint32_t>(c), cand.colour_class};
    const std::int64_t at[3] = {item.x, item.y, item.z};
    for (int a = 0; a < 3; ++a) {
      occupied_min_[a] = std::min(occupied_min_[a], at[a]);
      occupied_max_[a] = std::max(occupied_max_[a], at[a]);
    }
    const std::uint32_t bucket = bucketOf(columnHash(item.x, item.y, item.colour), item.z, mask_);
    candidate_cell_[c] = bucket;
    ++cell_start_[bucket + 1];
  }
  std::partial_sum(cell_start_.begin(), cell_start_.end(), cell_start_.begin());
  cell_items_.resize(cell_start_[table]);
  fill_.assign(cell_start_.begin(), cell_start_.end() - 1);
  for (std::size_t c = 0; c < m; ++c) {
    if (candidate_cell_[c] < table) cell_items_[fill_[candidate_cell_[c]]++] = candidate_items_[c];
  }
}

}  // namespace core
}  // namespace mirror_mocap
