// Box-constrained least squares, two ways: a cold-started method that accepts rank-deficient
// problems (the signed distance's min ||B_f f - G||, more rotors than rows), and a warm-started
// one for the strictly convex problems solved every step of the 1 kHz loop (rotor health).
#pragma once

#include <array>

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

// Working set of a box-constrained problem: each variable free, at a bound, or fixed (lo = hi).
enum BoundStatus : signed char { kFree = 0, kAtLower = 1, kAtUpper = 2, kFixed = 3 };
using BoundState = std::array<signed char, kMaxDim>;

// min 1/2 e^T H e - r^T e subject to lo <= e <= hi, H symmetric positive definite (at most 16
// variables): a primal active-set method warm-started from `start` (clipped) and the working
// set `state`, which it updates. Exact at termination; no heap allocation.
SmallVector box_qp(const SmallMatrix& h, const SmallVector& r, const SmallVector& lo,
                   const SmallVector& hi, const SmallVector& start, BoundState& state);

}  // namespace quadcap
