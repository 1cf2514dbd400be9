// Nonlinear multicopter model at near-hover (docs/method.md §3, paper eqs. 1-14, signs made
// consistent).
//
// State x = [phi, theta, psi, h, p, q, r, v_h] (rad, m, rad/s, m/s; h positive up), virtual
// control u = [T, L, M, N] (N, N m). Everything is fixed-size: these run once or more per 1 kHz
// step.
#pragma once

#include <Eigen/Dense>

#include "quadcap/rotor_limit.hpp"

#include <cmath>

namespace quadcap {

using State = Eigen::Matrix<double, 8, 1>;
using Control = Eigen::Matrix<double, 4, 1>;
using StateJacobian = Eigen::Matrix<double, 8, 8>;

// Max-size Eigen types of the loops, up to kMaxRotors rotors.
using RotorVector = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxRotors, 1>;
using Effectiveness = Eigen::Matrix<double, 4, Eigen::Dynamic, 0, 4, kMaxRotors>;  // B_f

struct RigidBody {
    double mass = 1.0;     // kg
    double gravity = 9.8;  // m/s^2
    Eigen::Vector3d inertia = Eigen::Vector3d::Ones();  // J_x, J_y, J_z, kg m^2
};

// x' = G(x) + B(x) u (docs/method.md §3).
inline State state_derivative(const RigidBody& body, const State& x, const Control& u) {
    const double sphi = std::sin(x(0)), cphi = std::cos(x(0));
    const double stheta = std::sin(x(1)), ctheta = std::cos(x(1));
    const double ttheta = stheta / ctheta;
    const double p = x(4), q = x(5), r = x(6);
    const double jx = body.inertia(0), jy = body.inertia(1), jz = body.inertia(2);
    const double s = q * sphi + r * cphi;
    State dx;
    dx(0) = p + ttheta * s;
    dx(1) = q * cphi - r * sphi;
    dx(2) = s / ctheta;
    dx(3) = x(7);
    dx(4) = ((jy - jz) * q * r + u(1)) / jx;
    dx(5) = ((jz - jx) * p * r + u(2)) / jy;
    dx(6) = ((jx - jy) * p * q + u(3)) / jz;
    dx(7) = cphi * ctheta * u(0) / body.mass - body.gravity;
    return dx;
}

// d/dx of state_derivative at (x, u): the kinematic terms and the x-dependence of B(x) u.
inline StateJacobian state_jacobian(const RigidBody& body, const State& x, const Control& u) {
    const double sphi = std::sin(x(0)), cphi = std::cos(x(0));
    const double stheta = std::sin(x(1)), ctheta = std::cos(x(1));
    const double ttheta = stheta / ctheta;
    const double p = x(4), q = x(5), r = x(6);
    const double jx = body.inertia(0), jy = body.inertia(1), jz = body.inertia(2);
    const double s = q * sphi + r * cphi;   // yaw-plane rate
    const double sp = q * cphi - r * sphi;  // ds/dphi
    StateJacobian a = StateJacobian::Zero();
    a(0, 0) = ttheta * sp;
    a(0, 1) = s / (ctheta * ctheta);
    a(0, 4) = 1.0;
    a(0, 5) = ttheta * sphi;
    a(0, 6) = ttheta * cphi;
    a(1, 0) = -s;
    a(1, 5) = cphi;
    a(1, 6) = -sphi;
    a(2, 0) = sp / ctheta;
    a(2, 1) = s * ttheta / ctheta;
    a(2, 5) = sphi / ctheta;
    a(2, 6) = cphi / ctheta;
    a(3, 7) = 1.0;
    a(4, 5) = (jy - jz) * r / jx;
    a(4, 6) = (jy - jz) * q / jx;
    a(5, 4) = (jz - jx) * r / jy;
    a(5, 6) = (jz - jx) * p / jy;
    a(6, 4) = (jx - jy) * q / jz;
    a(6, 5) = (jx - jy) * p / jz;
    a(7, 0) = -sphi * ctheta * u(0) / body.mass;
    a(7, 1) = -cphi * stheta * u(0) / body.mass;
    return a;
}

// One step of classical fourth-order Runge-Kutta with u held over the step (zero-order hold).
inline State rk4_step(const RigidBody& body, const State& x, const Control& u, double dt) {
    const State k1 = state_derivative(body, x, u);
    const State k2 = state_derivative(body, x + 0.5 * dt * k1, u);
    const State k3 = state_derivative(body, x + 0.5 * dt * k2, u);
    const State k4 = state_derivative(body, x + dt * k3, u);
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
}

// Wraps an angle difference into [-pi, pi).
inline double wrap_angle(double a) {
    constexpr double kPi = 3.14159265358979323846;
    return a - 2.0 * kPi * std::floor((a + kPi) / (2.0 * kPi));
}

}  // namespace quadcap
