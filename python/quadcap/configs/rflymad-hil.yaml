# The RflyMAD hardware-in-the-loop quadrotor (../shared/data/rflymad-hil-motor-failure, its
# README: RflySim CopterSim's "450" model flown by PX4 v1.12.3 on a Pixhawk 4): airframe, thrust
# curve and how to read its logs (`quadcap replay`), plus a hover scenario of the same vehicle
# (`quadcap simulate rflymad-hil`).
airframe:
  name: rflymad-hil
  mass: 2.0843         # kg
  gravity: 9.8         # m/s^2
  inertia: [0.01731, 0.01977, 0.03026]   # kg m^2 (J_x, J_y, J_z)
  # f_max = c_t (a + b)^2 = 1.6575e-5 (1197.53 + 238.2)^2 = 34.166 N at full throttle;
  # k_mu = 1.4232e-7 / 1.6575e-5 m (reactive torque and thrust both go with w^2)
  rotor_defaults: {arm: 0.225, k_mu: 0.008586, f_min: 0.0, f_max: 34.166}
  rotors:              # PX4 Quad-X motor order; angle from body x (forward) towards y (right)
    - {angle: 45, spin: 1}     # motor 1, front right, CCW
    - {angle: 225, spin: 1}    # motor 2, rear left, CCW
    - {angle: 315, spin: -1}   # motor 3, front left, CW
    - {angle: 135, spin: -1}   # motor 4, rear right, CW

log:
  motors: [1, 2, 3, 4]        # the rotor driven by motor output 0, 1, ... (output[i]: motor i+1)
  commands: auto              # these v1.12 logs have actuator_outputs (PWM) only
  rates: auto                 # vehicle_angular_velocity, else sensor_combined (gyro_rad)
  # The HIL outputs run from 1000 to 2000 us (900 disarmed) into CopterSim; the logged
  # PWM_MAIN_MIN/MAX (1075/1950) are the autopilot's settings and do not apply to the simulator.
  pwm: {min: 1000, max: 2000, from_log: false}   # us
  thrust:                     # throttle s = (PWM - 1000) / 1000 in [0, 1]
    model: rotor_speed        # f = c_t max(a s + b, 0)^2 (rotor speed a s + b, rad/s)
    c_t: 1.6575e-5            # N s^2
    a: 1197.53                # rad/s per unit throttle
    b: 238.2                  # rad/s
    stop_below: 0.05          # CopterSim: w = 0 for s < 0.05
    # hover check: m g / 4 = 5.107 N -> w = 555.1 rad/s -> s = 0.2646 (PWM 1264.6); the logs
    # hover at 1264-1265 us (tests/test_flightlog_px4.py). battery_status is a constant 16 V.

controller:
  type: pd
  gains: {thrust: [10.0, 8.0], roll: [5.0, 0.8], pitch: [5.0, 0.8], yaw: [2.0, 0.4]}
  reference: {h: 10.0, psi: initial}

sim:
  dt: 0.001
  duration: 20.0
  seed: 2023
  initial_state: {phi: 0.0, theta: 0.0, psi: 0.0, h: 10.0}
  crash: {attitude_limit: 80.0, ground: 0.0}

truth_noise:
  process_density: 0.01        # (rad/s)^2/s on p, q, r and (m/s)^2/s on v_h
  measurement_variance: 0.001  # per 1 ms sample

# The replay runs this filter at the log's rate (about 220 Hz here). px4-quadx's tuning (it may be
# revised for this vehicle): Q and R are in state units and kept; R_d keeps its lost-thrust density
# of 1 N^2/s per rotor, recomputed for this geometry.
estimator:
  tuning: spectral
  Q: 0.1               # (rad/s)^2/s, (m/s)^2/s: for the unmodelled motion of a real flight
  # a rotor's hover thrust f_h (5.11 N) lost within a second at one sigma: f_h^2 per s
  # per rotor, through diag(B_f B_f^T) = [4, 4 (r/sqrt 2)^2, .., 4 k_mu^2] (docs/method.md §9.5)
  R_d: [104.3, 2.64, 2.64, 0.00769]
  # per sample, what PX4's estimator logs: attitude 0.002 rad, rates 0.01 rad/s, h and v_h 0.02
  R: [4.0e-6, 4.0e-6, 4.0e-6, 4.0e-4, 1.0e-4, 1.0e-4, 1.0e-4, 4.0e-4]
  P0: 0.001
  rotor_health: {guard: 0.05, tie_break: 0.01}

faults:
  - rotor: 1
    step: {at: 8.0, to: 0.7}

assessment:
  measure: recovery    # rho_T of the hover linearisation, T = 0.8 s, N = 8 (as paper.yaml)
  T: 0.8
  N: 8
  capability_from: exact
  rho_fit:             # quadcap fit-rho configs/rflymad-hil.yaml --seed 1 (R^2 = 0.61, held-out
    family: quadratic  # 0.60: the best held-out of the paper's three families)
    coefficients: [0.1483369564668799, -0.01878116220089967, 1.0069434554410948]
  # Controller coefficient epsilon of the PD above (docs/method.md §6.2), measured by
  #   quadcap epsilon configs/rflymad-hil.yaml --trials 250000 --seed 190105
  # 123340 of 250000 trials: 95% Wilson interval [0.4914, 0.4953] (half-width <= 0.002).
  # It rates the PD above on this airframe, not PX4's own controller, whose epsilon a log
  # cannot give.
  epsilon: 0.4934
