# The paper's quadrotor (Liu, Zhao, Yang, Quan, Cai, CCC 2014; SPEC section 2): "+" layout,
# reactive torque/thrust ratio k_mu = 1 (the paper's "eta"), thrust 0..6 N per rotor.
airframe:
  name: paper-quadrotor
  mass: 1.535          # kg
  gravity: 9.8         # m/s^2
  inertia: [0.0411, 0.0478, 0.0599]   # kg m^2 (J_x, J_y, J_z)
  rotor_defaults: {arm: 0.28, k_mu: 1.0, f_min: 0.0, f_max: 6.0}
  rotors:              # angle in degrees from body x towards y; spin = sign of yaw torque
    - {angle: 0, spin: -1}
    - {angle: 90, spin: 1}
    - {angle: 180, spin: -1}
    - {angle: 270, spin: 1}
