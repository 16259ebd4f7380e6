// Same-colour candidates near a point: a spatial hash of one frame's candidates in cubic cells,
// filled by a counting sort. Tracking queries it for its gates, head-pose acquisition for head
// markers next to a hypothesis.
#pragma once

#include <Eigen/Core>

#include <algorithm>
#include <cstdint>
#include <vector>

#include "mirror_mocap/core/types.h"

namespace mirror_mocap {
namespace core {

class CandidateGrid {
 public:
  // Rebuilds the grid over the frame's candidates, cells `cell` metres wide. Candidates with a
  // non-finite position are never visited; those beyond 2^52 cells share the outermost cell.
  void build(const CandidateFrame& frame, double cell);

  // Calls visit(candidate index) once for every candidate of `colour` in the cells that meet the
  // cube [p - radius, p + radius]: all candidates within `radius` of p, and some farther ones.
  // radius <= cell keeps a query to at most 2 cells per axis. Bounded whatever p and radius are:
  // a non-finite p or radius visits nothing, the cells are clipped to those the candidates occupy,
  // and a cube of more cells than there are candidates is answered by one pass over them.
  template <typename Visit>
  void forEachNear(const Eigen::Vector3d& p, double radius, std::uint8_t colour, Visit&& visit) const {
    std::int64_t lo[3], hi[3];
    for (int a = 0; a < 3; ++a) {
      const double from = (p[a] - radius) * inv_cell_, to = (p[a] + radius) * inv_cell_;
      if (!(from <= to)) return;  // NaN, or a negative radius
      lo[a] = std::max(cellIndex(from), occupied_min_[a]);
      hi[a] = std::min(cellIndex(to), occupied_max_[a]);
      if (lo[a] > hi[a]) return;  // no candidate's cell (also: no candidates)
    }
    const double cells =
        static_cast<double>(hi[0] - lo[0] + 1) * static_cast<double>(hi[1] - lo[1] + 1) * static_cast<double>(hi[2] - lo[2] + 1);
    if (cells > static_cast<double>(cell_items_.size()) + kCellsBeforeScan) {
      for (std::uint32_t c = 0; c < candidate_items_.size(); ++c) {
        if (candidate_cell_[c] > mask_) continue;  // not finite: never found
        const Item& item = candidate_items_[c];
        if (item.colour == colour && item.x >= lo[0] && item.x <= hi[0] && item.y >= lo[1] && item.y <= hi[1] &&
            item.z >= lo[2] && item.z <= hi[2])
          visit(item.candidate);
      }
      return;
    }
    // A column of cells (x, y, z lo..hi) lies in consecutive buckets, in z order (two runs where
    // it wraps around the table): one range of items per (x, y), read in the order of the cells.
    // Distinct cells (or colours) may hash alike: a bucket's items are matched to the cells
    // visited, so that each candidate is visited once, from its own cell.
    const std::uint64_t column_cells = static_cast<std::uint64_t>(hi[2] - lo[2]) + 1;
    for (std::int64_t x = lo[0]; x <= hi[0]; ++x) {
      for (std::int64_t y = lo[1]; y <= hi[1]; ++y) {
        const std::uint32_t column = columnHash(x, y, colour);
        if (column_cells > mask_) {
          // More cells than buckets: the column wraps onto itself, so its cells are read in turn.
          for (std::int64_t z = lo[2]; z <= hi[2]; ++z) {
            const std::uint32_t cell = bucketOf(column, z, mask_);
            visitRange(cell_start_[cell], cell_start_[cell + 1], x, y, z, z, colour, visit);
          }
          continue;
        }
        const std::uint32_t first = bucketOf(column, lo[2], mask_);
        const std::uint64_t end = first + column_cells;
        if (end <= static_cast<std::uint64_t>(mask_) + 1) {
          visitRange(cell_start_[first], cell_start_[end], x, y, lo[2], hi[2], colour, visit);
        } else {
          visitRange(cell_start_[first], cell_start_[mask_ + 1], x, y, lo[2], hi[2], colour, visit);
          visitRange(cell_start_[0], cell_start_[end - (mask_ + 1)], x, y, lo[2], hi[2], colour, visit);
        }
      }
    }
  }

  // The cell of a scaled coordinate (position / cell), clamped to +-2^52 cells so that the
  // conversion is defined and cell ranges cannot overflow (farther positions share the outermost
  // cell). x not NaN.
  static std::int64_t cellIndex(double x) {
    constexpr double kMaxCell = 4503599627370496.0;  // 2^52
    return floorToInt(std::min(std::max(x, -kMaxCell), kMaxCell));
  }

 private:
  // floor(x) as an integer for finite x in range, without the libm call std::floor is on x86-64
  // without SSE4.1 (several per query), and without a branch (taken for half the coordinates of a
  // face around x = 0: mispredicted).
  static std::int64_t floorToInt(double x) {
    const std::int64_t t = static_cast<std::int64_t>(x);  // towards zero
    return t - static_cast<std::int64_t>(static_cast<double>(t) > x);
  }
  struct Item {
    std::int64_t x, y, z;  // the candidate's cell
    std::uint32_t candidate;
    std::uint8_t colour;
  };
  // Same-colour candidates share a bucket only with their own colour: every query is for one
  // colour. A cell's bucket is its column's hash plus its z, so that a column's cells take
  // consecutive buckets.
  static std::uint32_t columnHash(std::int64_t x, std::int64_t y, std::uint8_t colour) {
    const std::uint64_t h = static_cast<std::uint64_t>(x) * 73856093ull ^ static_cast<std::uint64_t>(y) * 19349663ull ^
                            static_cast<std::uint64_t>(colour) * 2654435761ull;
    return static_cast<std::uint32_t>(h ^ (h >> 29));
  }
  static std::uint32_t bucketOf(std::uint32_t column, std::int64_t z, std::uint32_t mask) {
    return (column + static_cast<std::uint32_t>(static_cast<std::uint64_t>(z))) & mask;
  }
  // Visits the items of [begin, end) in cell (x, y, z_lo..z_hi) of the colour.
  template <typename Visit>
  void visitRange(std::uint32_t begin, std::uint32_t end, std::int64_t x, std::int64_t y, std::int64_t z_lo, std::int64_t z_hi,
                  std::uint8_t colour, Visit& visit) const {
    for (std::uint32_t k = begin; k < end; ++k) {
      const Item& item = cell_items_[k];
      if (item.x == x && item.y == y && item.z >= z_lo && item.z <= z_hi && item.colour == colour) visit(item.candidate);
    }
  }
  // A query whose cube spans this many more cells than there are candidates scans the candidates.
  static constexpr double kCellsBeforeScan = 64.0;

  double inv_cell_ = 1.0;
  std::uint32_t mask_ = 0;
  // The cells the finite candidates occupy, per axis (min > max: none).
  std::int64_t occupied_min_[3] = {1, 1, 1}, occupied_max_[3] = {0, 0, 0};
  std::vector<std::uint32_t> cell_start_ = std::vector<std::uint32_t>(2, 0);  // bucket ranges into cell_items_
  std::vector<Item> cell_items_;                                              // by bucket
  std::vector<Item> candidate_items_;                                         // by candidate
  std::vector<std::uint32_t> candidate_cell_;
  std::vector<std::uint32_t> fill_;
};

}  // namespace core
}  // namespace mirror_mocap
