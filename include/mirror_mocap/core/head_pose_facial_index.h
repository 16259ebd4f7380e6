// The head pose's lookups of facial markers among one frame's candidates: for each facial marker,
// the nearest candidate of its colour near where a pose puts it (the facial shape's update, the
// facial fit) or whether there is one (the facial support). Hundreds of such lookups run on every
// measured frame, so the index is built once per frame, holds only the facial colours' candidates,
// and answers a lookup from the few columns of cells it meets.
//
// Answers are exactly CandidateGrid's (cells as wide, the same cells visited, ties of distance to
// the candidate CandidateGrid visits last): the cells are columns along z in a dense array over
// the candidates' x, y cells, each holding its candidates' positions in candidate order. A frame
// whose candidates spread over too many columns for that array is answered through a
// CandidateGrid instead.
#pragma once

#include <Eigen/Core>

#include <array>
#include <cstdint>
#include <vector>

#include "mirror_mocap/core/candidate_grid.h"
#include "mirror_mocap/core/types.h"

namespace mirror_mocap {
namespace core {

class FacialCandidateIndex {
 public:
  // The colour classes that will be looked up (those of the facial markers).
  explicit FacialCandidateIndex(const std::vector<std::uint8_t>& colours = {});

  // Rebuilds the index over the frame's candidates of the given colours, cells `cell` metres wide.
  void build(const CandidateFrame& frame, double cell);

  // The nearest candidate of `colour` within `radius` of p (squared distance <= radius^2), or -1.
  // radius <= cell / 2, as CandidateGrid::forEachNear visits at most 2 cells per axis then.
  int nearest(const Eigen::Vector3d& p, double radius, std::uint8_t colour) const;
  // Whether a candidate of `colour` lies within `radius` of p.
  bool anyWithin(const Eigen::Vector3d& p, double radius, std::uint8_t colour) const;
  // Whether this frame's lookups go through the columns (else through a CandidateGrid).
  bool dense() const { return dense_; }

 private:
  struct Item {
    Eigen::Vector3d position;
    std::int64_t z;  // the candidate's cell along z
    std::uint32_t candidate;
    std::uint32_t x;  // its cell along x, from min_x_
  };
  // Calls visit(item, y cell, in cells) for the items of `slot` in the columns that meet the cube
  // [p - radius, p + radius], y-major, then x, then candidate order; `in cells`: the item's cell
  // meets the cube along z as well (the cells CandidateGrid visits). Stops when visit returns
  // true, and then returns true.
  template <typename Visit>
  bool forEachNear(const Eigen::Vector3d& p, double radius, int slot, Visit&& visit) const;

  std::array<std::int16_t, 256> slot_;  // per colour class: its slot, or -1 (not looked up)
  int slots_ = 0;
  double inv_cell_ = 1.0;
  bool dense_ = true;
  // Columns: per slot, y and x cells from their minimum, x fastest.
  std::int64_t min_x_ = 1, min_y_ = 1, max_x_ = 0, max_y_ = 0, width_ = 0, height_ = 0;
  std::vector<std::uint32_t> column_start_;                // item ranges into items_, per column (+1)
  std::vector<Item> items_;                                // by column, then candidate
  std::vector<Item> candidate_items_;                      // the frame's items, in candidate order
  std::vector<std::array<std::int64_t, 2>> candidate_xy_;  // their x, y cells
  std::vector<std::size_t> candidate_column_;              // their columns
  std::vector<std::uint32_t> fill_;
  const CandidateFrame* frame_ = nullptr;  // for the grid's answers
  CandidateGrid grid_;                     // when the columns would be too many
};

}  // namespace core
}  // namespace mirror_mocap
