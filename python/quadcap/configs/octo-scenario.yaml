# An octocopter assessment scenario: eight of the Du hexacopter's rotors on a ring, spins
# PNPNPNPN (preset octo; docs/method.md §2), under the paper's PD controller and noise, with
# rotor 1 wearing out from t = 1 s. k_hat comes from the bounded least-squares fit with a
# tie-breaker (docs/method.md §5.2).
airframe:
  preset: octo         # Du mass, inertia and rotors; rotor i at (i-1)*45 deg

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
  # 0.1 N^2/s of lost thrust per rotor through diag(B_f B_f^T) = [8, 4 r^2, 4 r^2, 8 k_mu^2]
  R_d: [0.8, 0.03025, 0.03025, 0.008]
  R: 0.001
  P0: 0.001
  rotor_health: {guard: 0.05, tie_break: 0.01}

faults:
  - rotor: 1
    ramp: {start: 1.0, rate: 0.1, floor: 0.0}   # k_1 = 1 - 0.1 (t - 1)

assessment:
  # rho_T with T = 0.8 s as configs/paper.yaml but N = 4 steps (nested in N = 8): the N = 4 table
  # has 48,968 rows, the N = 8 one 12.07 million (1.6 GB of rows, about 30 s to build), and a
  # full pass over it, which the certified evaluation needs each time k_hat leaves its largest
  # box (about 5 times per run), reads all of it (docs/method.md §4.4).
  measure: recovery
  T: 0.8               # s
  N: 4
  # rho_fit left out: the multilinear surrogate on k is built from the table when the run starts.
  # With rotor 1 at 0.1 (t = 10 s) rho_T is still 1.478 (1.717 healthy): P stays above 0.07.
  capability_from: exact
  epsilon_trials: {steps: 4}   # the trials' ball radius: rho_T of the healthy octocopter at N = 4
  # Controller coefficient epsilon of this PD (docs/method.md §6.2), measured by
  #   quadcap epsilon configs/octo-scenario.yaml --trials 250000 --seed 190103
  # 102486 of 250000 trials (236 crashed): 95% Wilson interval [0.4080, 0.4119] (half-width <= 0.002).
  epsilon: 0.4099
