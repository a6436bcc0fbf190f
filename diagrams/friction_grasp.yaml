# The friction grasp (issue 14): the cube held only by the squeeze of a pad on each tool.
# Run one: dualarm run --scenario_file diagrams/friction_grasp.yaml \
#            --scenario_name msmic_tanh --output results/friction_msmic
#
# The same controllers, gains, trajectory and wrist sensing as circle_transport.yaml; the
# controller's model still carries half the cube on each arm. Only the station differs:
# station.grasp: friction (dualarm_drake/station/pads.py, dualarm_drake/model/friction.py).
# - Pads: 60 x 10 x 60 mm boxes, compliant hydroelastic, modulus 5e6 Pa (a rubber's Young's
#   modulus), resolution hint 0.01 m (ignored for boxes), against the rigid hydroelastic
#   cube. Drake's compliant box has the pressure E d / (half-thickness), so a pad is
#   3.6e6 N/m stiff: the 15 N squeeze is 4.2 um of penetration, placed so at the start
#   (computed, not settled).
# - Friction mu = 2.0 static and dynamic on pads and cube (soft rubber on a dry hard face).
#   The smallest squeeze that holds the 3.375 kg cube, m (g + a_max) / (2 mu): 8.27 N at
#   rest, 8.50 N on the circle (a_max = 0.28 m/s^2); the paper's 15 N is 1.76x that.
#   mu = 1.5 (threshold 11.3 N) held the static hold but lost the cube on the circle at
#   t = 3.67 s: arm A's wrist passes near its singularity (q6 -> -0.10 rad) and the roll
#   error that the weld grasp absorbs twists the pads, whose torsional friction is small
#   while they carry the weight at 73 % of the cone (README, "Friction grasp").
# - Desired internal force: the 15 N squeeze plus the internal moment a force-only face
#   contact has, -/+ (m/2) g d = 1.2651 N m about x (d = 0.0765 m, tool to COM): the
#   controller's model welds half the cube to each tool, and with a zero moment in F_eId
#   its feed-forward would ask each pad for 1.27 N m, more than a 60 mm pad transmits at
#   15 N (N a / 2 = 0.45 N m): the pads tip (friction.face_grasp_internal_wrench).
# - Dissipation: SAP's relaxation time 1 ms (the pads' Kelvin-Voigt damping k tau).
# - Plant: Drake's MultibodyPlantConfig, SAP at 1 ms, strict hydroelastic contact (point
#   contact, box on box, dropped the cube at every squeeze tried); polygon contact surfaces
#   (Drake's default; triangles multiply the contact points). The other plant settings tried
#   for speed (SAP's near-rigid threshold, the lagged and similar approximations) are not
#   used: docs/friction_grasp.md, "Speed".
# - Pad shape: station.friction.pad_geometry: pyramid (station/pads.py::pad_shape), a Convex
#   pyramid on the contact face. It presses the cube like Drake's compliant box (the same four
#   contact triangles, pressure E d / h) with 8 tetrahedra instead of 44 and no rim
#   constraints for SAP: the friction circle in about half the box's time, with the same
#   grasp results (docs/friction_grasp.md, "Speed").

msmic_tanh: &base
  duration: 10.0
  station: &station
    grasp: friction
    plant_config:
      time_step: 0.001
      contact_model: hydroelastic
      discrete_contact_approximation: sap
    friction:
      mu_static: 2.0
      mu_dynamic: 2.0
      pad_hydroelastic_modulus: 5.0e+6
      pad_resolution_hint: 0.01
      pad_size: [0.06, 0.01, 0.06]
      pad_geometry: pyramid
      relaxation_time: 0.001
  trajectory: {kind: circle, radius: 0.2, period: 10.0}
  controller: !Msmic &law
    eta: 2.0
    epsilon: 10.0
    Lambda: [60, 60, 60, 60, 60, 60, 60, 60, 60, 60, 60, 60, 60, 60]
    switching_gain: [5, 5, 5, 5, 5, 5, 5, 5, 5, 5, 5, 5, 5, 5]
  impedance: &impedance
    M_m: [1, 100, 1, 1, 1, 1, 1, 100, 1, 1, 1, 1]
    B_m: [40, 100, 40, 40, 40, 40, 40, 100, 40, 40, 40, 40]
    K_m: [400, 0, 400, 400, 400, 400, 400, 0, 400, 400, 400, 400]
    K_eId: [0, 5, 0, 0, 0, 0, 0, 5, 0, 0, 0, 0]
    F_eId: [0, 15, 0, -1.2651, 0, 0, 0, -15, 0, 1.2651, 0, 0]

smic_sgn:
  <<: *base
  controller: !Smic {<<: *law}

# The MSMIC(tanh) law on the nominal circle, no impedance and no internal-force term: the
# pads start at 15 N, but nothing keeps the squeeze.
ifc:
  <<: *base
  controller: !Ifc {<<: *law}

# Static hold at the desired squeeze (MSMIC holding the start pose).
hold:
  <<: *base
  duration: 2.0
  trajectory: {kind: hold}

# The squeeze below the threshold: 6 N < m g / (2 mu) = 8.27 N. The cube starts squeezed at
# 6 N (the pads placed for it) and slides out.
below_threshold:
  <<: *base
  duration: 2.0
  trajectory: {kind: hold}
  impedance:
    <<: *impedance
    F_eId: [0, 6, 0, -1.2651, 0, 0, 0, -6, 0, 1.2651, 0, 0]
