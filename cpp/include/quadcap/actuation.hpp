// The airframe's actuation as every closed loop and assessment takes it (docs/method.md §2-3):
// the rigid body, the control effectiveness B_f and the rotor thrust bounds. One spec, held by
// the simulation's, the replay's and the epsilon Monte Carlo's specs.
#pragma once

#include "quadcap/dynamics.hpp"

namespace quadcap {

struct Actuation {
    RigidBody body;
    Eigen::MatrixXd B_f;           // 4 x m, rows [T, L, M, N]
    Eigen::VectorXd f_min, f_max;  // N, per rotor

    int rotors() const { return static_cast<int>(B_f.cols()); }
    // B_f 4 x m with 4 <= m <= kMaxRotors, one bound per rotor, mass and inertia > 0; throws
    // std::invalid_argument naming the field.
    void validate() const;
};

}  // namespace quadcap
