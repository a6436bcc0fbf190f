# Circle transport (paper section 5, eq. 38, Figs. 8-16).
# Run one: dualarm run --scenario_file diagrams/circle_transport.yaml \
#            --scenario_name msmic_tanh --output results/msmic_tanh
#
# The paper's values: eta = 2, epsilon = 10, T = 10 s, r = 0.2 m, a 15 N squeeze along world
# y (arm A pushes +y, arm B -y), K_eId = 5 on each arm's y force only.
# Our choices (the paper printed them as figures that did not survive):
# - Lambda = 60 1/s: with eta = 2 the joint servo's position gain is eta*Lambda*M; 60 keeps the
#   object path error about a millimetre at a 1 ms control period (pole at 60 rad/s, far
#   below the 1 kHz loop rate); docs/DESIGN.md §12 records the alternatives tried.
# - switching gain k = 5 rad/s^2 per joint: SMIC applies K = diag(k) inside M (eq. 26); MSMIC
#   applies K_i = k_i M_ii(q_start) N m outside (eq. 29), so both switch with the same torque
#   size, and MSMIC's discrete loop (rate about k^2/epsilon = 2.5 1/s) is far from the
#   1 ms stability limit (docs/DESIGN.md §8).
# - Impedance (admittance reading of eq. 21): on the squeeze axis (y) M_m = 100 kg,
#   B_m = 100 N s/m, K_m = 0. K_m = 0 gives zero steady-state force error; M_m must keep the
#   squeeze loop's ratio K_eId M_X / M_m under its limit (docs/DESIGN.md §6; `dualarm run`
#   prints the margin), or the force loop, which feeds xi'' into the joint acceleration
#   reference, diverges. Other axes (no force reference, F_d = 0): M_m = 1, B_m = 40,
#   K_m = 400, a critically damped 20 rad/s compliance for an external wrench F_d.

msmic_tanh:
  duration: 10.0
  trajectory: {kind: circle, radius: 0.2, period: 10.0}
  controller: !Msmic
    eta: 2.0
    epsilon: 10.0
    Lambda: [60, 60, 60, 60, 60, 60, 60, 60, 60, 60, 60, 60, 60, 60]
    switching_gain: [5, 5, 5, 5, 5, 5, 5, 5, 5, 5, 5, 5, 5, 5]
  impedance:
    M_m: [1, 100, 1, 1, 1, 1, 1, 100, 1, 1, 1, 1]
    B_m: [40, 100, 40, 40, 40, 40, 40, 100, 40, 40, 40, 40]
    K_m: [400, 0, 400, 400, 400, 400, 400, 0, 400, 400, 400, 400]
    K_eId: [0, 5, 0, 0, 0, 0, 0, 5, 0, 0, 0, 0]
    F_eId: [0, 15, 0, 0, 0, 0, 0, -15, 0, 0, 0, 0]

# MSMIC(tanh) at the paper's own sampling period (its section 5: dt = 0.01 s), as control
# period and plant step. The paper's eta = 2, epsilon = 10 and K_eId = 5 and our M_m = 100 kg
# hold there; our switching gain k = 5 does not: at 10 ms the tanh's slope K^2 / epsilon
# makes the servo alone unstable (the one-tick map at q_start holds k <= 3.5; `dualarm run`
# refuses k = 5 and names that bound) and the torque chatters tick by tick. Along the circle
# the arms' mass matrix steepens that slope (k = 3 chatters near t = 3.5 s); k = 2.5 keeps
# every torque step under 0.4 N m. docs/studies.md#the-papers-sampling-period has the runs.
msmic_tanh_paper_period:
  duration: 10.0
  control_period: 0.01
  station: {plant_config: {time_step: 0.01}}
  trajectory: {kind: circle, radius: 0.2, period: 10.0}
  controller: !Msmic
    eta: 2.0
    epsilon: 10.0
    Lambda: [60, 60, 60, 60, 60, 60, 60, 60, 60, 60, 60, 60, 60, 60]
    switching_gain: [2.5, 2.5, 2.5, 2.5, 2.5, 2.5, 2.5, 2.5, 2.5, 2.5, 2.5, 2.5, 2.5, 2.5]
  impedance:
    M_m: [1, 100, 1, 1, 1, 1, 1, 100, 1, 1, 1, 1]
    B_m: [40, 100, 40, 40, 40, 40, 40, 100, 40, 40, 40, 40]
    K_m: [400, 0, 400, 400, 400, 400, 400, 0, 400, 400, 400, 400]
    K_eId: [0, 5, 0, 0, 0, 0, 0, 5, 0, 0, 0, 0]
    F_eId: [0, 15, 0, 0, 0, 0, 0, -15, 0, 0, 0, 0]

smic_sgn:
  duration: 10.0
  trajectory: {kind: circle, radius: 0.2, period: 10.0}
  controller: !Smic
    eta: 2.0
    epsilon: 10.0
    Lambda: [60, 60, 60, 60, 60, 60, 60, 60, 60, 60, 60, 60, 60, 60]
    switching_gain: [5, 5, 5, 5, 5, 5, 5, 5, 5, 5, 5, 5, 5, 5]
  impedance:
    M_m: [1, 100, 1, 1, 1, 1, 1, 100, 1, 1, 1, 1]
    B_m: [40, 100, 40, 40, 40, 40, 40, 100, 40, 40, 40, 40]
    K_m: [400, 0, 400, 400, 400, 400, 400, 0, 400, 400, 400, 400]
    K_eId: [0, 5, 0, 0, 0, 0, 0, 5, 0, 0, 0, 0]
    F_eId: [0, 15, 0, 0, 0, 0, 0, -15, 0, 0, 0, 0]

# Impedance-free baseline: the MSMIC(tanh) torque law tracking the nominal circle, with no
# impedance model and no internal-force term (docs/DESIGN.md §2).
ifc:
  duration: 10.0
  trajectory: {kind: circle, radius: 0.2, period: 10.0}
  controller: !Ifc
    eta: 2.0
    epsilon: 10.0
    Lambda: [60, 60, 60, 60, 60, 60, 60, 60, 60, 60, 60, 60, 60, 60]
    switching_gain: [5, 5, 5, 5, 5, 5, 5, 5, 5, 5, 5, 5, 5, 5]

# MSMIC(tanh) without the J^T F_eId feed-forward: the squeeze comes only from the impedance
# loop through servo error, closer to the paper's structure: the force settles faster than the
# paper's, but the anisotropic servo stiffness sags the object (docs/DESIGN.md §10).
msmic_tanh_no_ff:
  duration: 10.0
  trajectory: {kind: circle, radius: 0.2, period: 10.0}
  controller: !Msmic
    eta: 2.0
    epsilon: 10.0
    Lambda: [60, 60, 60, 60, 60, 60, 60, 60, 60, 60, 60, 60, 60, 60]
    switching_gain: [5, 5, 5, 5, 5, 5, 5, 5, 5, 5, 5, 5, 5, 5]
  impedance:
    M_m: [1, 100, 1, 1, 1, 1, 1, 100, 1, 1, 1, 1]
    B_m: [40, 100, 40, 40, 40, 40, 40, 100, 40, 40, 40, 40]
    K_m: [400, 0, 400, 400, 400, 400, 400, 0, 400, 400, 400, 400]
    K_eId: [0, 5, 0, 0, 0, 0, 0, 5, 0, 0, 0, 0]
    F_eId: [0, 15, 0, 0, 0, 0, 0, -15, 0, 0, 0, 0]
    internal_force_feedforward: false
