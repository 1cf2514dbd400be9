// The 12-state extended Kalman filter of the paper's table 1 (docs/method.md §5.1): X = [x; d], x
// the 8
// states, d = [d_T, d_L, d_M, d_N] the fault vector (u = u_c - d, paper eq. 13) as a random walk.
//
// Discretisation is explicit Euler at the loop's dt: X+ = X + dt f(X, u_c). The transition
// Jacobian is the full one, I + dt [[df/dx, -B(x)], [0, 0]], with df/dx holding the kinematic
// terms and the x-dependence of B(x)(u_c - d); the paper's table abbreviates it to dG/dx, with
// which d would never be corrected. All eight states are measured (H = [I 0]).
#pragma once

#include "quadcap/dynamics.hpp"

namespace quadcap {

using Augmented = Eigen::Matrix<double, 12, 1>;
using Covariance = Eigen::Matrix<double, 12, 12>;
using Measurement = Eigen::Matrix<double, 8, 1>;

struct EkfTuning {
    // Per-step variances (the caller converts spectral densities with q dt).
    Eigen::Vector4d process = Eigen::Vector4d::Zero();  // on p, q, r, v_h (paper's Q, D)
    Eigen::Vector4d fault = Eigen::Vector4d::Zero();    // on d (paper's R_d)
    Measurement measurement = Measurement::Ones();      // on y (paper's R)
    Eigen::Matrix<double, 12, 1> initial = Augmented::Ones();  // diagonal of P0
};

class FaultEkf {
public:
    FaultEkf() = default;
    FaultEkf(const RigidBody& body, const EkfTuning& tuning, double dt);

    void reset(const State& x0);  // x_hat = x0, d_hat = 0, P = P0

    // Prior (table 1, lines 1-2) with the commanded virtual control u_c held over the step.
    void predict(const Control& u_c);
    // The same with the fault walk's per-step covariance q_d (4 x 4) instead of diag(R_d), and
    // a known change of d at the start of the step, `drift` (d + drift is held over the step).
    void predict(const Control& u_c, const Eigen::Matrix4d& q_d, const Control& drift);
    // Posterior (lines 3-5) from a measurement of all eight states.
    void update(const Measurement& y);

    const Augmented& estimate() const { return x_; }
    const Covariance& covariance() const { return p_; }
    // Of the last update: y - x_prior (the prior's eight states) and diag(P_prior) + R.
    const Measurement& innovation() const { return innovation_; }
    const Measurement& innovation_variance() const { return innovation_variance_; }

    // The prior of an estimate (x, P) over one step with u_c held, as predict() forms it; the
    // outputs may alias the inputs. For a smoother that revisits the filter's steps: q_d the
    // step's fault walk, drift the step's known change of d (predict), and pft, if given,
    // receives P F^T (F the transition Jacobian), which the prior's covariance is built from.
    void prior(const Augmented& x, const Covariance& p, const Control& u_c, Augmented& x_prior,
               Covariance& p_prior) const;
    void prior(const Augmented& x, const Covariance& p, const Control& u_c,
               const Eigen::Matrix4d& q_d, const Control& drift, Augmented& x_prior,
               Covariance& p_prior, Covariance* pft = nullptr) const;
    // diag(R_d): the per-step covariance of the tuning's random walk of d.
    Eigen::Matrix4d fault_walk() const { return q_diag_.tail<4>().asDiagonal(); }

private:
    RigidBody body_;
    double dt_ = 1e-3;
    Augmented q_diag_ = Augmented::Zero();
    Measurement r_diag_ = Measurement::Ones();
    Augmented p0_diag_ = Augmented::Ones();
    Augmented x_ = Augmented::Zero();
    Covariance p_ = Covariance::Identity();
    Measurement innovation_ = Measurement::Zero();
    Measurement innovation_variance_ = Measurement::Zero();
};

}  // namespace quadcap
