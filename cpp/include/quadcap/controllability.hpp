// Controllability of a multicopter at hover with bounded rotor thrusts (docs/method.md §4.1-4.2).
//
// The attainable virtual controls form the zonotope Omega = {B_f f : f_min <= f <= f_max}.
// ACAI (Du, Quan, Yang, Cai, JGCD 2015) is the toolbox-convention margin of the hover point G in
// Omega; the signed distance is the Euclidean one, from a bounded least-squares problem outside.
#pragma once

#include "quadcap/attainable_set.hpp"

namespace quadcap {

// Available control authority index (toolbox convention, docs/method.md §4.2).
double acai(MatrixRef bf, VectorRef f_min, VectorRef f_max, VectorRef g);

// ACAI for each row of `efficiencies` (cases x m): rotor j's column is scaled by eta_j.
Vector acai_batch(MatrixRef bf, VectorRef f_min, VectorRef f_max, VectorRef g,
                  MatrixRef efficiencies);

// Euclidean signed distance from G to the boundary of Omega: the margin inside, minus the
// distance min_f ||B_f f - G|| outside (0 on the boundary or when Omega has no interior and
// contains G).
double signed_distance(MatrixRef bf, VectorRef f_min, VectorRef f_max,
                       VectorRef g);

// Rank of the Kalman controllability matrix [B, AB, ..., A^(n-1) B].
int kalman_rank(MatrixRef a, MatrixRef b);

}  // namespace quadcap
