// Bounded-variable least squares: min ||A x - b|| subject to lo <= x <= hi.
#pragma once

#include "quadcap/zonotope.hpp"

namespace quadcap {

// Lawson-Hanson active-set method extended to two-sided bounds (Stark and Parker 1995). It starts
// with every variable at its lower bound and frees one variable at a time; a variable is freed
// only when it is not in the span of the free columns, so the free columns stay independent and
// each subproblem has a unique solution, also when A has more columns than rows. A has at most
// kMaxDim rows and columns.
SmallVector bounded_least_squares(const Eigen::Ref<const Matrix>& a,
                                  const Eigen::Ref<const Vector>& b,
                                  const Eigen::Ref<const Vector>& lo,
                                  const Eigen::Ref<const Vector>& hi);

}  // namespace quadcap
