// Same-colour candidates near a point: a spatial hash of one frame's candidates in cubic cells,
// filled by a counting sort. Tracking queries it for its gates, head-pose acquisition for head
// markers next to a hypothesis.
#pragma once

#include <Eigen/Core>

#include <cstdint>
#include <vector>

#include "mirror_mocap/core/types.h"

namespace mirror_mocap {
namespace core {

class CandidateGrid {
 public:
  // Rebuilds the grid over the frame's candidates, cells `cell` metres wide. Candidates with a
  // non-finite position are never visited.
  void build(const CandidateFrame& frame, double cell);

  // Calls visit(candidate index) once for every candidate of `colour` in the cells that meet the
  // cube [p - radius, p + radius]: all candidates within `radius` of p, and some farther ones.
  // radius <= cell keeps a query to at most 2 cells per axis.
  template <typename Visit>
  void forEachNear(const Eigen::Vector3d& p, double radius, std::uint8_t colour, Visit&& visit) const {
    const std::int64_t lo[3] = {floorToInt((p.x() - radius) * inv_cell_), floorToInt((p.y() - radius) * inv_cell_),
                                floorToInt((p.z() - radius) * inv_cell_)};
    const std::int64_t hi[3] = {floorToInt((p.x() + radius) * inv_cell_), floorToInt((p.y() + radius) * inv_cell_),
                                floorToInt((p.z() + radius) * inv_cell_)};
    // Distinct cells (or colours) may hash alike: a bucket's items are matched to the cell visited,
    // so that each candidate is visited once, from its own cell.
    for (std::int64_t x = lo[0]; x <= hi[0]; ++x) {
      for (std::int64_t y = lo[1]; y <= hi[1]; ++y) {
        for (std::int64_t z = lo[2]; z <= hi[2]; ++z) {
          const std::uint32_t cell = hashCell(x, y, z, colour, mask_);
          for (std::uint32_t k = cell_start_[cell]; k < cell_start_[cell + 1]; ++k) {
            const Item& item = cell_items_[k];
            if (item.z == z && item.y == y && item.x == x && item.colour == colour) visit(item.candidate);
          }
        }
      }
    }
  }

 private:
  struct Item {
    std::int64_t x, y, z;  // the candidate's cell
    std::uint32_t candidate;
    std::uint8_t colour;
  };
  // Same-colour candidates share a bucket only with their own colour: every query is for one colour.
  static std::uint32_t hashCell(std::int64_t x, std::int64_t y, std::int64_t z, std::uint8_t colour, std::uint32_t mask) {
    const std::uint64_t h = static_cast<std::uint64_t>(x) * 73856093ull ^ static_cast<std::uint64_t>(y) * 19349663ull ^
                            static_cast<std::uint64_t>(z) * 83492791ull ^ static_cast<std::uint64_t>(colour) * 2654435761ull;
    return static_cast<std::uint32_t>(h ^ (h >> 29)) & mask;
  }
  // floor(x) as an integer for finite x in range, without the libm call std::floor is on x86-64
  // without SSE4.1 (several per query).
  static std::int64_t floorToInt(double x) {
    const std::int64_t t = static_cast<std::int64_t>(x);  // towards zero
    return static_cast<double>(t) > x ? t - 1 : t;
  }

  double inv_cell_ = 1.0;
  std::uint32_t mask_ = 0;
  std::vector<std::uint32_t> cell_start_ = std::vector<std::uint32_t>(2, 0);  // bucket ranges into cell_items_
  std::vector<Item> cell_items_;       // by bucket
  std::vector<Item> candidate_items_;  // by candidate
  std::vector<std::uint32_t> candidate_cell_;
  std::vector<std::uint32_t> fill_;
};

}  // namespace core
}  // namespace mirror_mocap
