# A hexacopter assessment scenario: the Du PNPNPN hexacopter (Du, Quan, Yang, Cai, JGCD 2015;
# docs/method.md §2) under the paper's PD controller and noise, with rotor 1 wearing out from t = 1 s.
# For more than four rotors k_hat comes from a bounded least-squares fit with a tie-breaker
# (docs/method.md §5.2). PNPNPN cannot hover with a rotor failed: its ACAI falls with k_1 and
# reaches 0 only at k_1 = 0, while the PD controller's pitch error grows (P reaches 0 first).
airframe:
  name: hexa-pnpnpn
  mass: 1.535          # kg
  gravity: 9.80        # m/s^2
  inertia: [0.0411, 0.0478, 0.0599]   # kg m^2 (J_x, J_y, J_z)
  rotor_defaults: {arm: 0.275, k_mu: 0.1, f_min: 0.0, f_max: 6.125}
  rotors:              # rotor i at (i-1)*60 deg; spin P = +1, N = -1
    - {angle: 0, spin: 1}
    - {angle: 60, spin: -1}
    - {angle: 120, spin: 1}
    - {angle: 180, spin: -1}
    - {angle: 240, spin: 1}
    - {angle: 300, spin: -1}

controller:
  gains: {thrust: [10.0, 8.0], roll: [5.0, 0.8], pitch: [2.0, 0.8], yaw: [2.0, 0.4]}
  reference: {h: 10.0, psi: initial}

sim:
  dt: 0.001
  duration: 10.0
  seed: 2015
  initial_state: {phi: 0.0, theta: 0.0, psi: 0.0, h: 10.0}
  crash: {attitude_limit: 80.0, ground: 0.0}

truth_noise:
  process_density: 0.01        # (rad/s)^2/s, (m/s)^2/s
  measurement_variance: 0.001  # per sample

estimator:
  tuning: spectral
  Q: 0.01
  # 0.1 N^2/s of lost thrust per rotor through diag(B_f B_f^T) = [6, 3 r^2, 3 r^2, 6 k_mu^2]
  R_d: [0.6, 0.02269, 0.02269, 0.006]
  R: 0.001
  P0: 0.001
  rotor_health: {guard: 0.05, tie_break: 0.01}

faults:
  - rotor: 1
    ramp: {start: 1.0, rate: 0.1, floor: 0.0}   # k_1 = 1 - 0.1 (t - 1)

assessment:
  # rho_T (T = 0.8 s, N = 8 steps, as configs/paper.yaml), exact at k_hat every step: the
  # 88,792-row facet table is evaluated from a few certified candidate rows per step
  # (docs/method.md §4.4), so P divides a state norm by a state-space radius.
  measure: recovery
  T: 0.8               # s
  N: 8
  # rho_fit left out: the multilinear surrogate on k (4^6 grid over [0.6, 1]^6) is built from the
  # table when the run starts (recorded as rho_hat_fit; P uses the exact margin).
  capability_from: exact
  # Controller coefficient epsilon of this PD (docs/method.md §6.2; defaults as in configs/paper.yaml:
  # rho_T = 1.546 at T = 0.8 s, N = 8; success within 0.1 rho), measured by
  #   quadcap epsilon configs/hexa-scenario.yaml --trials 250000 --seed 190102
  # 102409 of 250000 trials (30 crashed): 95% Wilson interval [0.4077, 0.4116] (half-width <= 0.002).
  epsilon: 0.4096
