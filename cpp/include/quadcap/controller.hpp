// PD hover controller with hover feed-forward and allocation to rotor thrusts (docs/method.md §7,
// paper
// eq. 27 with the damping sign made consistent).
#pragma once

#include "quadcap/dynamics.hpp"

#include <cmath>
#include <stdexcept>

namespace quadcap {

using Allocation = Eigen::Matrix<double, Eigen::Dynamic, 4, 0, kMaxRotors, 4>;  // m x 4

struct PdGains {
    // Channel order [thrust, roll, pitch, yaw] (the virtual-control order).
    Eigen::Vector4d kp = Eigen::Vector4d::Zero();
    Eigen::Vector4d kd = Eigen::Vector4d::Zero();
};

struct HoverReference {
    double h = 0.0;    // m
    double psi = 0.0;  // rad
};

// The feed-forward m g / (cos phi cos theta) is limited by this floor on the cosine product, so
// that a vehicle on its side does not command unbounded thrust.
constexpr double kTiltCompensationFloor = 0.1;

// u_c = PD on the error to the hover reference (all rate targets zero) plus hover feed-forward.
inline Control pd_control(const RigidBody& body, const PdGains& g, const HoverReference& ref,
                          const State& x) {
    const double tilt = std::max(std::cos(x(0)) * std::cos(x(1)), kTiltCompensationFloor);
    Control u;
    u(0) = body.mass * body.gravity / tilt + g.kp(0) * (ref.h - x(3)) - g.kd(0) * x(7);
    u(1) = -g.kp(1) * x(0) - g.kd(1) * x(4);
    u(2) = -g.kp(2) * x(1) - g.kd(2) * x(5);
    u(3) = g.kp(3) * wrap_angle(ref.psi - x(2)) - g.kd(3) * x(6);
    return u;
}

// LQR state feedback on the hover linearisation (docs/method.md §3): u_c = feed-forward - K e, with
// e = x - x_ref (yaw error wrapped) and the same tilt-compensated hover feed-forward as the PD,
// so that the two controllers differ only in their feedback. K (4 x 8, channel order
// [T, L, M, N], state order of docs/method.md §2) is computed outside
// (quadcap.controller.lqr_gain).
using LqrGain = Eigen::Matrix<double, 4, 8>;

inline Control lqr_control(const RigidBody& body, const LqrGain& k, const HoverReference& ref,
                           const State& x) {
    const double tilt = std::max(std::cos(x(0)) * std::cos(x(1)), kTiltCompensationFloor);
    State e = x;
    e(2) = wrap_angle(x(2) - ref.psi);
    e(3) = x(3) - ref.h;
    Control u = -(k * e);
    u(0) += body.mass * body.gravity / tilt;
    return u;
}

enum class ControllerType { pd, lqr };

// The hover controller a run flies, a scenario's or epsilon's trials: the law, the gains of each
// law and the hover reference. ScenarioSpec and EpsilonSpec hold one.
struct ControllerSpec {
    ControllerType type = ControllerType::pd;
    PdGains gains;                       // the PD's (type pd)
    LqrGain lqr_gain = LqrGain::Zero();  // the LQR's K (type lqr)
    HoverReference reference;

    Control control(const RigidBody& body, const State& x) const {
        return type == ControllerType::lqr ? lqr_control(body, lqr_gain, reference, x)
                                           : pd_control(body, gains, reference, x);
    }
    // The state the controller holds: level and at rest at (h, psi).
    State hover_state() const {
        State x = State::Zero();
        x(2) = reference.psi;
        x(3) = reference.h;
        return x;
    }
    void validate() const {  // std::invalid_argument naming the field
        if (!gains.kp.allFinite() || !gains.kd.allFinite())
            throw std::invalid_argument("controller.gains: must be finite");
        if (!lqr_gain.allFinite()) throw std::invalid_argument("controller.lqr_gain: must be finite");
        if (!std::isfinite(reference.h) || !std::isfinite(reference.psi))
            throw std::invalid_argument("controller.reference: must be finite");
    }
};

// Rotor thrust commands f_c = clip(B_f^+ u_c, f_min, f_max): the least-norm allocation, clipped.
class Allocator {
public:
    Allocator() = default;
    Allocator(const Effectiveness& bf, const RotorVector& f_min, const RotorVector& f_max)
        : f_min_(f_min), f_max_(f_max) {
        if (bf.cols() < 4) throw std::invalid_argument("B_f: needs at least 4 rotors (columns)");
        // B_f has full row rank 4: B_f^+ = B_f^T (B_f B_f^T)^-1.
        const Eigen::Matrix4d gram = bf * bf.transpose();
        const Eigen::JacobiSVD<Eigen::Matrix4d> svd(gram);
        if (!(svd.singularValues()(3) > 1e-12 * svd.singularValues()(0)))
            throw std::invalid_argument("B_f: rank below 4, cannot allocate thrust, roll, "
                                        "pitch and yaw");
        pinv_ = bf.transpose() * gram.inverse();
    }
    void allocate(const Control& u, RotorVector& f) const {
        f.noalias() = pinv_ * u;
        f = f.cwiseMax(f_min_).cwiseMin(f_max_);
    }
    const Allocation& pseudo_inverse() const { return pinv_; }

private:
    Allocation pinv_;
    RotorVector f_min_, f_max_;
};

}  // namespace quadcap
