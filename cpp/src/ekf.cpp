#include "quadcap/ekf.hpp"

namespace quadcap {

FaultEkf::FaultEkf(const RigidBody& body, const EkfTuning& tuning, double dt)
    : body_(body), dt_(dt), r_diag_(tuning.measurement), p0_diag_(tuning.initial) {
    q_diag_.setZero();
    q_diag_.segment<4>(4) = tuning.process;
    q_diag_.segment<4>(8) = tuning.fault;
    reset(State::Zero());
}

void FaultEkf::reset(const State& x0) {
    x_.head<8>() = x0;
    x_.tail<4>().setZero();
    p_ = p0_diag_.asDiagonal();
}

void FaultEkf::predict(const Control& u_c) {
    const State x = x_.head<8>();
    const Control u = u_c - x_.tail<4>();  // u = u_c - d (paper eq. 13)
    const StateJacobian a = state_jacobian(body_, x, u);

    // F = I + dt [[A, -B(x)], [0, 0]]; B(x) maps d into p', q', r', v_h'.
    Covariance f = Covariance::Identity();
    f.topLeftCorner<8, 8>() += dt_ * a;
    const double tilt = std::cos(x(0)) * std::cos(x(1));
    f(4, 9) = -dt_ / body_.inertia(0);
    f(5, 10) = -dt_ / body_.inertia(1);
    f(6, 11) = -dt_ / body_.inertia(2);
    f(7, 8) = -dt_ * tilt / body_.mass;

    x_.head<8>() += dt_ * state_derivative(body_, x, u);
    p_ = (f * p_ * f.transpose()).eval();
    p_.diagonal() += q_diag_;
}

void FaultEkf::update(const Measurement& y) {
    Eigen::Matrix<double, 8, 8> s = p_.topLeftCorner<8, 8>();
    s.diagonal() += r_diag_;
    const Eigen::LLT<Eigen::Matrix<double, 8, 8>> llt(s);
    // Gain K = P H^T S^-1 = P[:, :8] S^-1, computed as (S^-1 P[:8, :])^T (S and P symmetric).
    const Eigen::Matrix<double, 12, 8> gain = llt.solve(p_.topRows<8>()).transpose();
    x_ += gain * (y - x_.head<8>());
    p_ -= (gain * p_.topRows<8>()).eval();
    p_ = (0.5 * (p_ + p_.transpose())).eval();
}

}  // namespace quadcap
