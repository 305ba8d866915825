# Three-Torsional-Spring Wing Hinge Model (TTSWHM) of the thesis, chapter 3 (Chiba University 2021),
# eq. 3.1-3.4 with the constants fitted in its section 3.2, and the reference stiffness k_0 of
# section 3.3. Read strictly by flap_ros.studies.hinge_study.load_ttswhm (an unknown or misspelt key
# is an error naming this file and the key).
#
# The values under `thesis_values` are copied as printed, in the THESIS' sign conventions; the code
# maps them to ours with `mapping` (flap_ros/core/frames.py: the thesis' positional angle runs opposite
# to ours, flap_ros/flight/trim.py and linearize.py; its feathering angle is measured from the
# perpendicular position, eta_thesis = 90 deg - eta; its elevation is positive dorsal, as ours).
# A torque conjugate to an angle whose sign flips flips as well, so stiffnesses, dampings and the drive
# d keep their sign; only the resting angles change. In our conventions (what the simulation uses):
#
#   stroke       T_phi   = -K_phi (phi - phi_0) + d sgn(phi')       phi_0 = -16.8 deg
#   feathering   T_eta   = -k_eta (eta - eta_0) - C_eta eta'        eta_0 = 90 - 1.7 = 88.3 deg
#   elevation    T_theta = -k_theta theta - c theta' + T_b          (eq. 3.4: c = c_1 / c_2, T_b piecewise)
#
# The offset of eta_0 is within the thesis' own scatter (1.7 +- 5.04 deg), so the sign of the map
# barely matters there (docs/hinge_study.md: 88.3 and 91.7 deg give the same power to 1e-4).

sources:
  eq_3_1: "thesis section 3.2, eq. 3.1: actively driven stroke spring, K_phi = 3.28 +- 0.13 e-5 N m, phi_0 = 16.8 +- 4.6 deg, d = 1.89 +- 0.22 e-5 N m, fitted to the stroke torque of Fig. 3.3a"
  eq_3_2: "thesis section 3.2, eq. 3.2: passive feathering spring with damping (Bergou et al. 2010), k_eta = 5.27 +- 0.48 e-6 N m, eta_0 = 1.7 +- 5.04 deg, C_eta = 8.51 +- 2.09 e-10 N m s, fitted at eta < 45 deg (Fig. 3.3b)"
  eq_3_3_3_4: "thesis section 3.2, eq. 3.3-3.4: minimal elevation model, k_theta = 1.16e-4 N m, c_1 = 1.33e-8 N m s, c_2 = -0.63e-8 N m s, t_s = 0.43 T, t_p = 0.97 T, T_b + T_a = 1.72e-5 N m outside [t_s, t_p] and 1.05e-5 N m inside (genetic-algorithm fit, Fig. 3.2, 3.3e)"
  k_0: "thesis section 3.3 and Fig. 3.1 caption: feathering-spring stiffness k_0 = 2.61e-6 N m (Kolomenskiy et al. 2019, J. Fluids Struct. 91, 102628)"
  wing_inertia: "thesis section 3.2: wing mass 0.76 mg, I_xx = 4.1e-11, I_yy = 1.3e-12, I_xy = -2.0e-12 kg m^2 (the simulation takes the wing's inertia from config/bumblebee.yaml, Table 2.1)"
  power: "thesis section 3.2 compares the total mean power of a rigid and an elastic hinge (Fig. 3.4); its printed figures are quoted in docs/hinge_study.md for comparison only"

thesis_values:                   # as printed; thesis sign conventions; SI (angles in degrees)
  K_phi_N_m_per_rad: 3.28e-5     # eq. 3.1
  phi_0_deg: 16.8                # eq. 3.1, offset positional angle (thesis' positional angle)
  d_N_m: 1.89e-5                 # eq. 3.1, power strength of delayed stretch activation
  k_eta_N_m_per_rad: 5.27e-6     # eq. 3.2
  eta_0_deg: 1.7                 # eq. 3.2, offset feathering angle (from the perpendicular position)
  C_eta_N_m_s_per_rad: 8.51e-10  # eq. 3.2
  k_theta_N_m_per_rad: 1.16e-4   # eq. 3.3-3.4
  c_1_N_m_s_per_rad: 1.33e-8     # eq. 3.4, t < t_s or t > t_p
  c_2_N_m_s_per_rad: -0.63e-8    # eq. 3.4, t_s <= t <= t_p
  torque_outside_N_m: 1.72e-5    # eq. 3.4, T_b + T_a for t < t_s or t > t_p
  torque_inside_N_m: 1.05e-5     # eq. 3.4, T_b + T_a for t_s <= t <= t_p
  t_s_fraction: 0.43             # eq. 3.4, t_s / T
  t_p_fraction: 0.97             # eq. 3.4, t_p / T
  k_0_N_m_per_rad: 2.61e-6       # section 3.3

mapping:                         # thesis -> ours: angle_ours = offset_deg + sign * angle_thesis
  phi_sign: -1.0                 # positional angle runs opposite (trim.py, linearize.py)
  phi_offset_deg: 0.0
  theta_sign: 1.0                # elevation positive dorsal in both (hinges.py)
  theta_offset_deg: 0.0
  eta_sign: -1.0                 # eta_thesis = 90 deg - eta (frames.py)
  eta_offset_deg: 90.0
