# The X quadrotor of the shared PX4 data set (../shared/data/px4-quadx-rotor-faults, its README
# and model file): airframe, thrust curve and how to read its logs (`quadcap replay`), plus a
# hover scenario of the same vehicle (`quadcap simulate`; the synthetic test logs come from it).
airframe:
  name: px4-quadx
  mass: 1.4            # kg
  gravity: 9.8         # m/s^2
  inertia: [0.0211, 0.0219, 0.0366]   # kg m^2 (J_x, J_y, J_z)
  # f_max = c_t (C_b U_b + w_b)^2 = 1.105e-5 (1148 - 141.4)^2 = 11.196 N at full throttle
  rotor_defaults: {arm: 0.225, k_mu: 0.0161, f_min: 0.0, f_max: 11.196}
  rotors:              # PX4 Quad-X motor order; angle from body x (forward) towards y (right)
    - {angle: 45, spin: 1}     # motor 1, front right, CCW
    - {angle: 225, spin: 1}    # motor 2, rear left, CCW
    - {angle: 315, spin: -1}   # motor 3, front left, CW
    - {angle: 135, spin: -1}   # motor 4, rear right, CW

log:
  motors: [1, 2, 3, 4]        # the rotor driven by motor output 0, 1, ... (output[i]: motor i+1)
  commands: auto              # actuator_motors (normalised, PX4 >= 1.14), else actuator_outputs (PWM)
  rates: auto                 # vehicle_angular_velocity, else sensor_combined (gyro_rad)
  pwm: {min: 1000, max: 2000, from_log: true}   # us; the log's PWM_MAIN_MIN/MAX win when present
  thrust:                     # throttle s = (PWM - min) / (max - min) in [0, 1]
    model: rotor_speed        # f = c_t max(a s + b, 0)^2 (rotor speed a s + b, rad/s)
    c_t: 1.105e-5             # N s^2
    a: 1148.0                 # C_b U_b, rad/s
    b: -141.4                 # w_b, rad/s


controller:
  type: pd
  gains: {thrust: [10.0, 8.0], roll: [5.0, 0.8], pitch: [5.0, 0.8], yaw: [2.0, 0.4]}
  reference: {h: 10.0, psi: initial}

sim:
  dt: 0.001
  duration: 20.0
  seed: 2022
  initial_state: {phi: 0.0, theta: 0.0, psi: 0.0, h: 10.0}
  crash: {attitude_limit: 80.0, ground: 0.0}

truth_noise:
  process_density: 0.01        # (rad/s)^2/s on p, q, r and (m/s)^2/s on v_h
  measurement_variance: 0.001  # per 1 ms sample

# The replay runs this filter at the log's rate (spectral densities times the log's step).
estimator:
  tuning: spectral
  Q: 0.1               # (rad/s)^2/s, (m/s)^2/s: ten times the simulated truth's, for the
                       # unmodelled motion of a real flight (command hold, motor lag, drag)
  # a rotor's hover thrust f_h (3.43 N) lost within a second at one sigma: f_h^2 per s
  # per rotor, through diag(B_f B_f^T) = [4, 4 (r/sqrt 2)^2, .., 4 k_mu^2] (docs/method.md §9.5)
  R_d: [47.0, 1.19, 1.19, 0.0122]
  # per sample, what PX4's estimator logs: attitude 0.002 rad, rates 0.01 rad/s, h and v_h 0.02
  R: [4.0e-6, 4.0e-6, 4.0e-6, 4.0e-4, 1.0e-4, 1.0e-4, 1.0e-4, 4.0e-4]
  P0: 0.001
  rotor_health: {guard: 0.05, tie_break: 0.01}

faults:
  - rotor: 2
    step: {at: 8.0, to: 0.7}

assessment:
  measure: recovery    # rho_T of the hover linearisation, T = 0.8 s, N = 8 (as paper.yaml)
  T: 0.8
  N: 8
  rho_fit:             # quadcap fit-rho configs/px4-quadx.yaml --seed 1 (R^2 = 0.55)
    family: double_exponential
    coefficients: [0.682618474245975, 0.397214951582482, 0.6245196564925035, -18.714659744009875]
  capability_from: exact
  # Controller coefficient epsilon of the PD above (docs/method.md §6.2), measured by
  #   quadcap epsilon configs/px4-quadx.yaml --trials 250000 --seed 190104
  # 137452 of 250000 trials: 95% Wilson interval [0.5479, 0.5518] (half-width <= 0.002).
  # It rates the PD above on this airframe, not PX4's own controller, whose epsilon a log
  # cannot give.
  epsilon: 0.5498
