# The paper's quadrotor (Liu, Zhao, Yang, Quan, Cai, CCC 2014; docs/method.md §2): "+" layout,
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

# ---------------------------------------------------------------- the paper's scenario (table 3)
# As docs/method.md §7 reads it. Noise in physical units (docs/method.md §5.1): the paper's Q and R_d are read as
# spectral densities, its R as a per-sample variance, and the filter is tuned consistently.
controller:
  type: pd             # pd (the paper's, gains below) or lqr (weights below; quadcap epsilon --controller)
  gains:               # [kp, kd] per channel, PD on the error (rate targets zero)
    thrust: [10.0, 8.0]
    roll: [5.0, 0.8]
    pitch: [2.0, 0.8]
    yaw: [2.0, 0.4]
  reference: {h: 10.0, psi: initial}   # hover at h = 10 m, psi_ref = psi(0)
  # LQR on the hover linearisation (docs/method.md §3), u = m g / (cos phi cos theta) - K (x - x_ref).
  # These are the defaults (Bryson's rule): Q = 1 / 1^2 on phi, theta, psi, h and 1 / 10^2 on
  # p, q, r, v_h; R = 1 / (channel half-range)^2 on [T, L, M, N] = [12 N, 1.68, 1.68, 12 N m].
  lqr:
    Q: [1, 1, 1, 1, 0.01, 0.01, 0.01, 0.01]
    R: [0.006944444444444444, 0.35430839002267575, 0.35430839002267575, 0.006944444444444444]

sim:
  dt: 0.001            # s, the paper's 1 ms step (truth: RK4, zero-order hold)
  duration: 10.0       # s
  seed: 2014           # default; --seed overrides
  initial_state: {phi: 0.5, theta: 0.5, psi: 5.5053, h: 10.0, p: 0.0, q: 0.0, r: 0.0, v_h: 0.0}
  crash: {attitude_limit: 80.0, ground: 0.0}   # deg on |phi|, |theta|; m on h

truth_noise:
  process_density: 0.01        # (rad/s)^2/s on p, q, r and (m/s)^2/s on v_h (per step: q dt)
  measurement_variance: 0.001  # per sample: rad^2, m^2, (rad/s)^2, (m/s)^2

estimator:
  tuning: spectral     # Q and R_d are spectral densities (per-step variance = value * dt)
  Q: 0.01              # = truth_noise.process_density
  # N^2/s on d = [d_T, d_L, d_M, d_N] (random walk): a lost-thrust density of 0.1 N^2/s per
  # rotor mapped through diag(B_f B_f^T) = [4, 2 r^2, 2 r^2, 4 k_mu^2] (the paper's 0.001 lags)
  R_d: [0.4, 0.01568, 0.01568, 0.4]
  R: 0.001             # = truth_noise.measurement_variance
  P0: 0.001            # the paper's P0 = 0.001 I
  rotor_health: {guard: 0.05, tie_break: 0.01}   # hold k_hat_i below 5% of f_max

faults:                # sigma = 0.0875 t (t from the start), from t = 1 s: a small jump, then a ramp
  - rotor: 2           # k_2 = 1 - 0.7 sigma
    points: [[1.0, 1.0], [1.0, 0.93875], [11.428571428571429, 0.3]]
  - rotor: 3           # k_3 = 1 - 0.9 sigma
    points: [[1.0, 1.0], [1.0, 0.92125], [11.428571428571429, 0.1]]

assessment:
  # rho is the recovery-region degree of controllability rho_T (the paper's definitions 1-2,
  # docs/method.md §4.3) of the hover linearisation, exact at k_hat from a facet table (docs/method.md §4.4). The paper
  # does not state T; T = 0.8 s is the horizon of its epsilon experiment (section 3.4), N = 8
  # zero-order-hold steps (quadcap's defaults; `quadcap rho-convergence`: within 1 % of N = 10).
  measure: recovery
  T: 0.8               # s
  N: 8
  # rho_hat(tau), tau = prod k_i (paper eqs. 24-25): the double exponential of
  # `quadcap fit-rho --seed 1` (300 cases, k uniform in [0.6, 1]^4, rho_T clipped at 0;
  # R^2 = 0.60: tau cannot tell which rotor is weak). The paper's own coefficients
  # [-1.304, -9.793, 1.161, 0.9444] are for its unstated T and do not reach 0 where hover ends.
  rho_fit:
    family: double_exponential
    coefficients: [1.8631326681745852, 1.4078708809267262, -1.9768079693806904, 1.1353437950181022]
  capability_from: exact   # P uses the exact margin of k_hat; the fit is recorded alongside
  # Controller coefficient epsilon (paper eqs. 19, 28; docs/method.md §6.2) of the PD above, measured by
  #   quadcap epsilon configs/paper.yaml --trials 250000 --seed 190101
  # 102018 of 250000 trials: 95% Wilson interval [0.4061, 0.4100] (half-width <= 0.002).
  # (Successes: back within 0.1 rho after 0.8 s. The LQR above: 0.5275 [0.518, 0.537] with
  # --controller lqr, 10000 trials, seed 2014.) Or read it from a results file:
  # `epsilon_file: paper-epsilon-pd.h5` instead of `epsilon`.
  epsilon: 0.4081
  epsilon_trials:      # the Monte Carlo of quadcap epsilon (these are the defaults)
    horizon: 0.8       # s, closed-loop time per trial (at sim.dt)
    rho: recovery      # ball radius: rho_T of the healthy airframe (T = horizon, N = steps), or a number
    steps: 8           # N of rho_T (rho_T = 0.9994 here)
    tolerance: 0.1     # success: ||x(T) - x_ref|| <= tolerance * rho (raw state units)
