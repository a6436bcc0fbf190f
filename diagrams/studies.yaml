# Studies beyond the paper (dualarm_drake/app/studies/). Each is tagged with its kind:
# !Pareto, !MonteCarlo or !Sensitivity (docs/studies.md#the-study-file). Run one:
#   dualarm study pareto [--workers N] [--scheduler tcp://host:8786] [--output DIR]
#   dualarm study robustness --samples 200 --seed 1
#   dualarm study sensitivity
# `make studies` runs all four into results/studies/.
#
# Duration: every study runs the paper's whole 10 s (the circle, or the disturbance test),
# so its numbers compare with the paper's figures and with docs/RESULTS.md. For a quick
# look give a shorter one, e.g. `--scenario_text '{duration: 2.0}'`.

pareto: !Pareto
  description: >
    SMIC(sgn) and MSMIC(tanh) at matched switching amplitude (the same k [rad/s^2] gives about
    the same switching torque: K = k inside M for SMIC, K_i = k M_ii(q_start) outside for
    MSMIC). MSMIC over k x epsilon (5 x 4); SMIC's sgn has no epsilon (eq. 26), so 20 values
    of k over the same range.
  scenario_file: circle_transport.yaml
  scenario_name: msmic_tanh
  controllers: [smic_sgn, msmic_tanh]
  switching_gain: [1, 2, 5, 10, 20]
  epsilon: [2, 5, 10, 30]
  smic_switching_gain: [1.0, 1.17, 1.37, 1.6, 1.88, 2.2, 2.57, 3.01, 3.52, 4.12, 4.83, 5.65,
                        6.61, 7.74, 9.06, 10.6, 12.4, 14.5, 17.0, 20.0]

pareto_disturbance: !Pareto
  axes: disturbance
  description: >
    The paper's own test of its claim (Figs. 17-19): joint 2 of arm A tracking sin t under
    f_d = 10 sin t N, SMIC(sgn) and MSMIC(tanh) at matched switching amplitude with the same
    k on every joint: joint-2 error after 2.5 s against its torque chatter. MSMIC over k x
    epsilon (6 x 4), SMIC over 20 values of k up to past its reaching condition (87 rad/s^2
    on A6, docs/DESIGN.md section 8).
  scenario_file: disturbance.yaml
  scenario_name: msmic_tanh
  controllers: [smic_sgn, msmic_tanh]
  switching_gain: [1, 2, 5, 10, 20, 50]
  epsilon: [2, 5, 10, 30]
  smic_switching_gain: [1.0, 1.27, 1.62, 2.07, 2.64, 3.36, 4.28, 5.46, 6.95, 8.86, 11.3, 14.4,
                        18.3, 23.4, 29.8, 37.9, 48.3, 61.6, 78.5, 100.0]

robustness: !MonteCarlo
  description: >
    Each law at the operating point the comparison study's tuning rule chose for it (gains).
    Each draw: the controller's model with the payload scaled by U(0.7, 1.3) and every link's
    mass and inertia by U(0.8, 1.2); wrist sensors with white noise (0.3 N, 0.015 N m per axis
    per tick) and a bias drawn per run (Gaussian, 0.5 N, 0.025 N m); the torque one control
    tick late; the arms starting off q_start by Gaussian joint offsets (0.005 rad), the grasp
    kept. Success, the same criteria for every law: completes, path RMS after 0.5 s <= 2 mm,
    the true squeeze inside +-5 % of 15 N from 1 s on (a law without a squeeze, IFC, fails
    it), largest torque step after 0.2 s <= 1 N m (the chatter line), no joint at its effort
    limit. Keeps its nominal performance: each law against its own nominal run, which reads
    the same white sensor noise (seed nominal_seed, none of the draws') with the model error,
    bias, delay and offset off: path error and largest torque step at most 2x the nominal's,
    the squeeze error at most the nominal's + 5 % of 15 N, each criterion reported.
  scenario_file: circle_transport.yaml
  scenario_name: msmic_tanh
  controllers: [msmic_tanh, smic_sgn, ifc]
  gains:
    msmic_tanh: {epsilon: 30, switching_gain: 1}
    smic_sgn: {switching_gain: 20}
    ifc: {epsilon: 30, switching_gain: 1}
  samples: 200
  seed: 1
  nominal_seed: 201
  scenario_text: |
    model_error:
      payload_scale: !Uniform {min: 0.7, max: 1.3}
      link_mass_scale: !Uniform {min: 0.8, max: 1.2}
    sensor_noise:
      stddev: [0.3, 0.3, 0.3, 0.015, 0.015, 0.015, 0.3, 0.3, 0.3, 0.015, 0.015, 0.015]
      bias: !GaussianVector
        mean: [0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]
        stddev: [0.5, 0.5, 0.5, 0.025, 0.025, 0.025, 0.5, 0.5, 0.5, 0.025, 0.025, 0.025]
    control_delay_ticks: 1
    initial_offset:
      q_a: !GaussianVector {mean: [0, 0, 0, 0, 0, 0, 0], stddev: [0.005]}
      q_b: !GaussianVector {mean: [0, 0, 0, 0, 0, 0, 0], stddev: [0.005]}

sensitivity: !Sensitivity
  description: >
    The squeeze-axis (y) impedance of both arms: K_eId, M_m, B_m one at a time around
    (5, 100 kg, 100 N s/m), a K_eId x M_m map, and the boundary in M_m bracketed by
    bisection at each K_eId against the derived limit M_m* (the one-tick map at the runs'
    own control period and plant step). Base: MSMIC(tanh) without the J^T F_eId
    feed-forward, so the squeeze comes from the impedance loop alone (with the feed-forward
    the force is at its target from the first ticks whatever these gains are). Stable: the
    run completes (no guard trips) and ends with the squeeze within 50 % of 15 N; the settling time is the first time after which it stays inside +-5 %.
  scenario_file: circle_transport.yaml
  scenario_name: msmic_tanh_no_ff
  nominal: [5.0, 100.0, 100.0]
  K_eId: [1, 2, 5, 8, 10, 12, 15]
  M_m: [20, 30, 40, 45, 50, 60, 100, 200, 400]
  B_m: [0, 25, 50, 100, 200, 400, 800]
  map_K_eId: [1, 2, 4, 8]
  map_M_m: [5, 10, 20, 30, 40, 60, 80]
  # The boundary in M_m by bisection to +-2 % at each K_eId, against the derived M_m*: at the
  # project's 1 ms (5 s runs: near the limit the period-2 mode grows or decays by e within
  # a few hundred ticks), and at the paper's 0.01 s control period and plant step with the
  # switching gain of scenario msmic_tanh_paper_period (at k = 5 no M_m is stable there).
  boundaries:
    - label: "1 ms"
      K_eId: [1, 2, 4, 5, 8]
      scenario_text: "{duration: 5.0}"
    - label: "10 ms"
      K_eId: [2, 5, 8]
      scenario_text: >-
        {control_period: 0.01, station: {plant_config: {time_step: 0.01}},
        controller: {switching_gain: [2.5, 2.5, 2.5, 2.5, 2.5, 2.5, 2.5, 2.5, 2.5, 2.5, 2.5, 2.5, 2.5, 2.5]}}

comparison: !Comparison
  description: >
    Every law of the registry that tracks the circle, each tuned by one rule on its own
    gains: the least object path RMS among its circle runs that complete, keep the largest
    torque step after 0.2 s at most 1 N m and the squeeze within 5 % of 15 N from 1 s on.
    That operating point then runs unchanged in the disturbance test (joint 2 under f_d) and
    on the same 20 robustness draws for every law (the robustness study's uncertainty), so
    the tests between laws are paired. The sliding-mode laws sweep their switching gain k
    [rad/s^2, on every joint] and, where the switching is outside M, epsilon; eta s alone
    sweeps eta; super-twisting its k1 and k2; the passive object controller its object and
    grasp stiffness; Caccavale's impedance its motion loop's K_P, with and without the
    J^T F_eId feed-forward the paper's laws have here; the other gains stay at their defaults
    (docs/laws.md).
  scenario_file: circle_transport.yaml
  scenario_name: msmic_tanh
  laws:
    - {law: msmic_tanh, gains: {switching_gain: [1, 5, 20], epsilon: [2, 10, 30]}}
    - {law: smic_sgn, gains: {switching_gain: [1, 2, 5, 10, 20, 50]}}
    - {law: ifc, gains: {switching_gain: [1, 5, 20], epsilon: [2, 10, 30]}}
    - {law: smic_eta, gains: {switching_gain: [1, 2, 5, 10, 20, 50]}}
    - {law: msmic_no_eta, gains: {switching_gain: [1, 5, 20], epsilon: [2, 10, 30]}}
    - {law: eta_only, gains: {eta: [1, 2, 5, 10]}}
    - {law: msmic_sgn, gains: {switching_gain: [1, 2, 5, 10, 20, 50]}}
    - {law: msmic_sat, gains: {switching_gain: [1, 5, 20], epsilon: [2, 10, 30]}}
    - {law: super_twisting, gains: {k1: [5, 15, 45], k2: [100, 400, 1600]}}
    - {law: passive_object, gains: {K_o: [1000, 4000, 8000], grasp_stiffness: [250, 1000, 4000]}}
    - {law: caccavale_impedance, gains: {K_P: [400, 1600, 6400], internal_force_feedforward: [0, 1]}}
  samples: 20
  seed: 1
  robustness_text: |
    model_error:
      payload_scale: !Uniform {min: 0.7, max: 1.3}
      link_mass_scale: !Uniform {min: 0.8, max: 1.2}
    sensor_noise:
      stddev: [0.3, 0.3, 0.3, 0.015, 0.015, 0.015, 0.3, 0.3, 0.3, 0.015, 0.015, 0.015]
      bias: !GaussianVector
        mean: [0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]
        stddev: [0.5, 0.5, 0.5, 0.025, 0.025, 0.025, 0.5, 0.5, 0.5, 0.025, 0.025, 0.025]
    control_delay_ticks: 1
    initial_offset:
      q_a: !GaussianVector {mean: [0, 0, 0, 0, 0, 0, 0], stddev: [0.005]}
      q_b: !GaussianVector {mean: [0, 0, 0, 0, 0, 0, 0], stddev: [0.005]}
  ablations:
    - {term: "eta s in eq. 29", with_law: msmic_tanh, without_law: msmic_no_eta}
    - {term: "eta s added to eq. 26", with_law: smic_eta, without_law: smic_sgn}
    - {term: "eq. 29's switching term", with_law: msmic_tanh, without_law: eta_only}
    - {term: "tanh for sgn (outside M)", with_law: msmic_tanh, without_law: msmic_sgn}
    - {term: "tanh for a boundary layer", with_law: msmic_tanh, without_law: msmic_sat}
    - {term: "sgn outside M for sgn inside", with_law: msmic_sgn, without_law: smic_eta}
    - {term: "the impedance (with its squeeze)", with_law: msmic_tanh, without_law: ifc}
