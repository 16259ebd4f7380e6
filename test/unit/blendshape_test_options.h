// Solver options for tests that recover known weights exactly: no temporal or sparsity terms, a
// ridge only against round-off, and sweeps until the weights stop moving.
#pragma once

#include "mirror_mocap/core/blendshape_solver.h"

namespace mirror_mocap {
namespace test {

inline core::BlendshapeSolverOptions unregularisedSolverOptions() {
  core::BlendshapeSolverOptions o;
  o.temporal_weight = 0.0;
  o.sparsity = 0.0;
  o.ridge = 1e-9;
  o.max_sweeps = 20000;
  o.tolerance = 1e-10;
  return o;
}

}  // namespace test
}  // namespace mirror_mocap
