// Fixed-interval Rauch-Tung-Striebel smoothing of the fault EKF (docs/method.md §5.1) over a
// recorded run: a backward pass over the filter's own linearisations. The forward pass keeps
// one FilterRecord per step (the posterior and the command held over the next step, about
// 1.4 kB); the backward pass recomputes each step's prior, and P F^T with it, from them with
// the same FaultEkf, so nothing but the record is stored. Its 12 x 12 algebra, as the
// filter's prior, runs in AVX2 where the CPU has it (src/columns.hpp).
#pragma once

#include "quadcap/ekf.hpp"

#include <vector>

namespace quadcap {

struct FilterRecord {
    Augmented estimate = Augmented::Zero();      // posterior X_i|i at t_i
    Covariance covariance = Covariance::Zero();  // its covariance P_i|i
    Control command = Control::Zero();           // u_c = B_f f_c held from t_i to t_i+1
    Eigen::Matrix4d fault_walk = Eigen::Matrix4d::Zero();  // q_d from t_i to t_i+1 (predict)
    Control drift = Control::Zero();  // the known change of d at t_i (predict)
};

// What the assessment at the smoothed estimate takes of each step: X_i|N and the d block of
// P_i|N.
struct SmoothedStep {
    Augmented estimate;
    Eigen::Matrix4d fault_covariance;
};

// Room for n records without value-initialising them. Where the kernel hands out transparent
// huge pages on request (Linux), the room asks for them: the records of a 4-minute log are
// about 86 MB, written once and read once, and the first touch of each 4 kB page (a page fault
// every third record) cost a third of the smoothing.
void reserve_records(std::vector<FilterRecord>& records, std::size_t n);

// The smoothed estimates X_i|N and covariances P_i|N of every record, from the last record back
// to the first (the last is its own smoothed estimate; its command is not used). With x_p, P_p
// the prior of step i+1 from record i and F its transition Jacobian:
//   C = P_i|i F^T P_p^-1              (a Cholesky factor of P_p, symmetric positive definite)
//   X_i|N = X_i|i + C (X_i+1|N - x_p)
//   P_i|N = P_i|i + C (P_i+1|N - P_p) C^T, symmetrised.
// P_i+1|N is carried from one step to the next, and of P_i|N only the d block is kept.
// `model` is the filter that produced the records (its dt, body and noise); checks for
// cancellation every 1024 steps.
std::vector<SmoothedStep> smooth(const FaultEkf& model, const std::vector<FilterRecord>& records);

}  // namespace quadcap
