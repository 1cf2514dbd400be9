#include "quadcap/ekf.hpp"

#include "columns.hpp"

#include <array>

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

namespace {

// Nonzero pattern of the augmented continuous Jacobian G (F = I + dt G): the kinematic and
// gyroscopic terms of df/dx, the x-dependence of the thrust term, and -B(x) coupling d into
// p', q', r', v_h'. Every other entry of G is zero for every state.
constexpr int kJacobianNonzeros = 25;
constexpr std::array<std::array<int, 2>, kJacobianNonzeros> kPattern{{
    {0, 0}, {0, 1}, {0, 4}, {0, 5}, {0, 6},  // phi'
    {1, 0}, {1, 5}, {1, 6},                  // theta'
    {2, 0}, {2, 1}, {2, 5}, {2, 6},          // psi'
    {3, 7},                                  // h'
    {4, 5}, {4, 6}, {5, 4}, {5, 6}, {6, 4}, {6, 5},  // p', q', r' (gyroscopic)
    {7, 0}, {7, 1},                          // v_h' (tilt)
    {4, 9}, {5, 10}, {6, 11}, {7, 8},        // -B(x): d_L, d_M, d_N, d_T
}};

// The nonzero entries of G at (x, u = u_c - d), in kPattern's order.
std::array<double, kJacobianNonzeros> jacobian_entries(const RigidBody& body, const State& x,
                                                       const Control& u) {
    const StateJacobian a = state_jacobian(body, x, u);
    std::array<double, kJacobianNonzeros> g{};
    for (int n = 0; n < kJacobianNonzeros - 4; ++n) g[n] = a(kPattern[n][0], kPattern[n][1]);
    g[21] = -1.0 / body.inertia(0);
    g[22] = -1.0 / body.inertia(1);
    g[23] = -1.0 / body.inertia(2);
    g[24] = -std::cos(x(0)) * std::cos(x(1)) / body.mass;
    return g;
}

// F P F^T = M + dt M G^T with M = F P = P + dt G P, and G P = (P G^T)^T as P is symmetric:
// the sparse products work on contiguous columns, and M^T = P F^T = P + dt P G^T comes first
// (into pft, the smoother's, when asked). p_prior may alias p.
template <int W>
__attribute__((always_inline)) inline void propagate(const double* g, double dt, const double* p,
                                                   double* pft, double* p_prior) {
    using V = columns::Columns<W>;
    constexpr int n = columns::kN;
    typename V::Column col[n], m[n];
    for (int j = 0; j < n; ++j) col[j] = V::load(p + j * n);
    for (int j = 0; j < n; ++j) m[j] = col[j];
#pragma GCC unroll 25
    for (int k = 0; k < kJacobianNonzeros; ++k)  // M^T = P + dt P G^T
        V::add(m[kPattern[k][0]], dt * g[k], col[kPattern[k][1]]);
    double own[n * n];
    double* mt = pft != nullptr ? pft : own;
    for (int j = 0; j < n; ++j) V::store(m[j], mt + j * n);
    double mm[n * n];
    for (int j = 0; j < n; ++j)
        for (int i = 0; i < n; ++i) mm[j * n + i] = mt[i * n + j];
    for (int j = 0; j < n; ++j) col[j] = V::load(mm + j * n);
    for (int j = 0; j < n; ++j) m[j] = col[j];
#pragma GCC unroll 25
    for (int k = 0; k < kJacobianNonzeros; ++k)  // M + dt M G^T
        V::add(m[kPattern[k][0]], dt * g[k], col[kPattern[k][1]]);
    for (int j = 0; j < n; ++j) V::store(m[j], p_prior + j * n);
}

using Propagate = void (*)(const double*, double, const double*, double*, double*);

void propagate_baseline(const double* g, double dt, const double* p, double* pft,
                        double* p_prior) {
    propagate<2>(g, dt, p, pft, p_prior);
}

QUADCAP_AVX2 void propagate_avx2(const double* g, double dt, const double* p, double* pft,
                                 double* p_prior) {
    propagate<4>(g, dt, p, pft, p_prior);
}

const Propagate kPropagate = columns::avx2() ? propagate_avx2 : propagate_baseline;

}  // namespace

void FaultEkf::prior(const Augmented& x_in, const Covariance& p_in, const Control& u_c,
                     Augmented& x_prior, Covariance& p_prior) const {
    prior(x_in, p_in, u_c, fault_walk(), Control::Zero(), x_prior, p_prior);
}

void FaultEkf::prior(const Augmented& x_in, const Covariance& p_in, const Control& u_c,
                     const Eigen::Matrix4d& q_d, const Control& drift, Augmented& x_prior,
                     Covariance& p_prior, Covariance* pft) const {
    const State x = x_in.head<8>();
    const Control u = u_c - (x_in.tail<4>() + drift);  // u = u_c - d (paper eq. 13)
    const std::array<double, kJacobianNonzeros> g = jacobian_entries(body_, x, u);
    kPropagate(g.data(), dt_, p_in.data(), pft == nullptr ? nullptr : pft->data(),
               p_prior.data());
    p_prior.diagonal().head<8>() += q_diag_.head<8>();
    p_prior.bottomRightCorner<4, 4>() += q_d;

    const State dx = state_derivative(body_, x, u);
    x_prior = x_in;
    x_prior.head<8>() += dt_ * dx;
    x_prior.tail<4>() += drift;
}

void FaultEkf::predict(const Control& u_c) { prior(x_, p_, u_c, x_, p_); }

void FaultEkf::predict(const Control& u_c, const Eigen::Matrix4d& q_d, const Control& drift) {
    prior(x_, p_, u_c, q_d, drift, x_, p_);
}

void FaultEkf::update(const Measurement& y) {
    // H = [I 0] and R diagonal: the eight measurements are independent scalars, and processing
    // them one after another gives the batch update of table 1 (lines 3-5) exactly, with no
    // matrix inverse: for state i, K = P e_i / (P_ii + R_i), X += K (y_i - x_i), P -= K P_i.
    innovation_ = y - x_.head<8>();
    innovation_variance_ = p_.diagonal().head<8>() + r_diag_;
    for (int i = 0; i < 8; ++i) {
        const Augmented column = p_.col(i);
        const double innovation_variance = column(i) + r_diag_(i);
        const Augmented gain = column / innovation_variance;
        x_ += gain * (y(i) - x_(i));
        p_.noalias() -= gain * column.transpose();
    }
    p_ = (0.5 * (p_ + p_.transpose())).eval();
}

}  // namespace quadcap
