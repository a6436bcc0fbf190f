# Disturbance test (paper section 5, Figs. 17-19).
# Run one: dualarm run --scenario_file diagrams/disturbance.yaml \
#            --scenario_name msmic_tanh --output results/disturbance_msmic
#
# The paper's words: joint 2 of arm A tracks q2 = sin(t), qd2 = cos(t), while
# f_d = 10 sin(t) N acts on arm A's end-effector along world z. Our choices:
# - The reference is the printed q2 = sin(t), not offset from q_start: the arm starts at
#   q_start2 = -0.61 rad, so the test opens with a 0.61 rad error, which is what makes
#   "the error is small after 2.5 s" a statement about convergence (offset: q_start
#   gives the variant without the initial error).
# - Every other joint of both arms holds q_start under the same law.
# - No cube (with_object: false): the paper's test is a single-arm joint-tracking test and
#   a welded cube would couple arm A's joint-2 swing into arm B through the closed chain.
# - MSMIC(tanh): the paper's eta = 2 and epsilon = 10, the circle's switching gain
#   k = 5 rad/s^2 (its eta s term does the reaching; see smic_sgn below for SMIC's), and
#   Lambda = 200 1/s instead of the circle's 60: f_d puts about 1.3 N m on the light wrist
#   joints, more than their switching amplitude K_i = k M_ii, and through M^-1 that wrist
#   error leaks into joint 2; Lambda = 200 holds it (docs/DESIGN.md §8 gives Lambda = 60 and a
#   larger k, both worse).
# - 10 s, the paper's run length.

msmic_tanh:
  duration: 10.0
  station: {with_object: false}
  trajectory: {kind: joint_sine, joint: 1, amplitude: 1.0, omega: 1.0, offset: zero}
  disturbance: {enabled: true, arm: iiwa_a, amplitude: 10.0, omega: 1.0, direction: [0, 0, 1]}
  controller: !Msmic
    eta: 2.0
    epsilon: 10.0
    Lambda: [200, 200, 200, 200, 200, 200, 200, 200, 200, 200, 200, 200, 200, 200]
    switching_gain: [5, 5, 5, 5, 5, 5, 5, 5, 5, 5, 5, 5, 5, 5]

# SMIC(sgn)'s switching gain is chosen by its reaching condition (docs/DESIGN.md §8,
# "a fair SMIC"). With this law s' = -K sgn(s) + M^-1 tau*, so joint i reaches and stays on its
# surface only if K_i > |M^-1 tau*|_i. Here the model is exact (no cube, no model_error), so
# tau* is the disturbance torque J^T f_d; along the reference (A2 = sin t, the rest at
# q_start) max |M^-1 J^T f_d| for A1..A7 is 1.5, 1.7, 5.2, 5.3, 46.5, 57.5, 34.8 rad/s^2
# (tests/test_experiments.py recomputes it and checks the gains below exceed it by 50 %).
# On top, joint A2 starts off its surface (s(0) = 1 + 200 x 0.61 = 123 rad/s) and must reach
# it inside the paper's 2.5 s window: k_A2 >= 123 / 2.5 + 1.7 = 51. So
#   k = [5, 55, 8, 8, 70, 87, 53] on arm A (1.5 x the bound, at least the circle's 5;
#   A2: 55) and 5 on arm B (no disturbance, exact model: any K > 0 reaches).
# With the circle's k = 5 everywhere instead, s_A2 does not reach its surface in the window and
# the wrists, whose K is below the disturbance they must reject, drift (docs/DESIGN.md §8).
smic_sgn:
  duration: 10.0
  station: {with_object: false}
  trajectory: {kind: joint_sine, joint: 1, amplitude: 1.0, omega: 1.0, offset: zero}
  disturbance: {enabled: true, arm: iiwa_a, amplitude: 10.0, omega: 1.0, direction: [0, 0, 1]}
  controller: !Smic
    eta: 2.0
    epsilon: 10.0
    Lambda: [200, 200, 200, 200, 200, 200, 200, 200, 200, 200, 200, 200, 200, 200]
    switching_gain: [5, 55, 8, 8, 70, 87, 53, 5, 5, 5, 5, 5, 5, 5]

# SMIC(sgn) with the circle's k = 5 on every joint (the gain of the first reproduction):
# below the reaching condition on the wrists and too slow to reach on A2. Kept to show
# what the gain, not the law, does.
smic_sgn_k5:
  duration: 10.0
  station: {with_object: false}
  trajectory: {kind: joint_sine, joint: 1, amplitude: 1.0, omega: 1.0, offset: zero}
  disturbance: {enabled: true, arm: iiwa_a, amplitude: 10.0, omega: 1.0, direction: [0, 0, 1]}
  controller: !Smic
    eta: 2.0
    epsilon: 10.0
    Lambda: [200, 200, 200, 200, 200, 200, 200, 200, 200, 200, 200, 200, 200, 200]
    switching_gain: [5, 5, 5, 5, 5, 5, 5, 5, 5, 5, 5, 5, 5, 5]

# MSMIC(tanh) tuned by its own condition, as smic_sgn is by its reaching condition: the
# assumption under eq. 36, -||s^T M^-1 K|| + s^T M^-1 tau* <= 0, holds when each K_i exceeds
# the disturbance torque it must reject, |M^-1 tau*|_i < k_i; the eta s term does the reaching,
# so A2 needs no more than that. The same 1.5 x the bound as smic_sgn's, at least the
# circle's 5: k = [5, 5, 8, 8, 70, 87, 53] on arm A, 5 on arm B. Figs. 17-19 compare it with
# smic_sgn (each law by its own condition), and msmic_tanh with smic_sgn_k5 (the same k).
msmic_tanh_eq36:
  duration: 10.0
  station: {with_object: false}
  trajectory: {kind: joint_sine, joint: 1, amplitude: 1.0, omega: 1.0, offset: zero}
  disturbance: {enabled: true, arm: iiwa_a, amplitude: 10.0, omega: 1.0, direction: [0, 0, 1]}
  controller: !Msmic
    eta: 2.0
    epsilon: 10.0
    Lambda: [200, 200, 200, 200, 200, 200, 200, 200, 200, 200, 200, 200, 200, 200]
    switching_gain: [5, 5, 8, 8, 70, 87, 53, 5, 5, 5, 5, 5, 5, 5]
