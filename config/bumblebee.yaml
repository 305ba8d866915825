# Bumblebee (Bombus ignitus): the insect of the thesis (Chiba University 2021, chapter 2).
# Read strictly by flap_ros.core.params.load_insect: an unknown, misspelt, missing, mistyped or
# non-physical value is an error naming this file and the dotted key.
# Units are in the key names (SI; kinematic angles in degrees; *_hat lengths in units of the wing
# length R). Body frame B: x toward the head, y left, z dorsal (FLU). Wing frame W: x chordwise toward
# the leading edge, y spanwise from hinge to tip, z normal.
# Numbers follow YAML 1.2 (flap_ros.core.config.load_yaml): 3.9e-4, 39e-5 and 1.0e3 are all floats.

species: Bombus ignitus          # the thesis' species (Table 2.1 caption)

morphology:
  body_mass_kg: 3.9099e-4        # m_b = 390.99 mg, Table 2.1 (body only; the wings are separate)
  wing_mass_kg: 7.6e-7           # m_w = 0.76 mg (one wing), Table 2.1
  # (Ixx, Iyy, Izz, Ixy) of one wing, Table 2.1, in the wing frame about the wing's OWN centre of mass.
  # The thesis does not name the reference point; it cannot be the hinge: the parallel-axis term
  # m_w (y_cg^2) = 0.76 mg (8.0 mm)^2 = 4.9e-11 kg m^2 alone exceeds the tabled Ixx = 4.1e-11.
  wing_inertia_W_kg_m2: [4.1e-11, 1.3e-12, 4.2e-11, -2.0e-12]   # Table 2.1 (I_w,xx, I_w,yy, I_w,zz, I_w,xy)
  body_inertia_B_kg_m2: [2.2e-9, 7.5e-9, 7.7e-9]               # Table 2.1 (I_b,xx, I_b,yy, I_b,zz), about the CoM
  wing_length_m: 0.0152          # R = 15.2 mm, Table 2.1
  body_length_m: 0.0163          # L = 16.3 mm, Table 2.1
  # Left wing hinge relative to the body centre of mass. Table 2.1 gives bR_h = (-6.8, 2.6, 2.6) mm
  # without stating its body-frame axes unambiguously. Physical reasoning: in a bumblebee the wing
  # hinges sit on the thorax, anterior and dorsal of the centre of mass (which lies near the
  # thorax-abdomen junction), so in our FLU body frame the left hinge is (+6.8, +2.6, +2.6) mm
  # (the thesis' -6.8 is read as an x axis pointing to the tail). Right hinge: mirror, y -> -y.
  hinge_B_m: [6.8e-3, 2.6e-3, 2.6e-3]            # Table 2.1 magnitudes, signs by the reasoning above
  wing_cg_W_m: [9.0e-4, 8.0e-3, 0.0]             # wR_wg = (0.9, 8.0, 0) mm, Table 2.1 (0.9 mm toward the leading edge)
  mean_chord_m: 4.1e-3           # c_m = 4.1 mm, Table 2.1
  flap_frequency_hz: 139.0       # f = 139 Hz, Table 2.1
  reference_velocity_m_s: 10.05  # U_ref = 10.05 m/s, Table 2.1 (= 2 Phi f R for Phi = 136.3 deg)
  air_density_kg_m3: 1.225       # ISA sea-level air density
  gravity_m_s2: 9.81             # standard gravity

body_aero:                       # simplified body model, eq. 2.24-2.27; coefficients of Table 2.5
  c_lift: 0.0701                 # C_bd,L, Table 2.5 (reference area R^2, eq. 2.24)
  c_drag_0: 0.0465               # C_bd,D(0), Table 2.5 (eq. 2.25)
  c_drag_90: 0.1604              # C_bd,D(pi/2), Table 2.5 (eq. 2.25)
  # Centre of pressure (x_p, 0, z_p) of eq. 2.27 relative to the CoM in units of the wing length R
  # (the length scale of eq. 2.24-2.25), converted to OUR body frame (x head, y left, z dorsal).
  # The thesis' body frame has x toward the tail: its hinge offset bR_h = (-6.8, 2.6, 2.6) mm lies
  # ahead of the CoM (as in a bumblebee) and its eq. 2.26 puts lambda = 0 for flight head first.
  # It is ours turned by pi about z, so x flips sign and z (dorsal, as for the hinge) does not:
  # Table 2.5's x_p = -0.3118 R becomes +0.3118 R (4.7 mm ahead of the CoM: head and thorax).
  # The hinge above went through the same conversion.
  x_p_hat: 0.3118                # x_p / R, Table 2.5 (-0.3118 in the thesis' tail-pointing x)
  z_p_hat: -0.0081               # z_p / R, Table 2.5

planform:
  kind: parametric               # Ellington beta-chord wing from R and c_m above (wing_geometry.parametric_planform)
  r2_hat: 0.55                   # r2(S)/R of bumblebee wings: Ellington (1984) Phil. Trans. B 305; Dudley & Ellington (1990) J. exp. Biol. 148
  le_fraction: 0.25              # feathering axis a quarter chord behind the leading edge (quasi-steady literature, e.g. Sun & Du 2003)
  root_offset_hat: 0.0           # chord starts at the hinge (the beta chord vanishes there); assumption
  n_elements: 50                 # blade elements; wing_geometry's default (r2 converged to 5e-5)
  # For a digitized wing instead: kind: fourier_file, path: <file.ini> (relative to this folder),
  # length_m: <R> (default: morphology.wing_length_m).
  # wing_mass: table (default: the CoM and inertia of morphology, Table 2.1) or planform (computed from
  # this planform with wing_mass_kg, flap_ros/core/wing_mass.py; leading_edge_mass_bias: 0 uniform).

hover_kinematics:
  # Parametric hover kinematics (docs/model.md); the thesis' measured hover kinematics
  # (its Fig. 2.2) are not public. The trim (section 5.2.3) adjusts phi_amplitude_deg, phi_mean_deg
  # and eta_mean_deg and writes them back here.
  frequency_hz: 139.0            # f of Table 2.1
  phi_amplitude_deg: 136.0       # peak-to-peak Phi; U_ref = 2 Phi f R (Table 2.1) gives 136.3 deg; Table 2.6 trims 135 deg at 45/0 deg, 1 m/s
  phi_mean_deg: -20.0            # initial guess: the hinge lies ~3 mm ahead of the CoM at 45 deg body pitch, so the stroke is centred behind it
  eta_mean_deg: 90.0             # symmetric half-strokes (wing perpendicular to the stroke plane at reversal)
  eta_amplitude_deg: 100.0       # peak-to-peak; mid-stroke geometric angle of attack 40 deg, typical of hovering insects (Table 2.6 trims 114-130 deg in forward flight)
  rotation_fraction: 0.25        # rotation per reversal = Delta_eta / max|d eta/dt| = T/4 (C = 0.93); assumption of the order of insect measurements
  theta_mean_deg: 0.0            # no elevation (deviation) in the baseline hover
  theta_amplitude_deg: 0.0       # semi-amplitude of theta_amplitude cos(4 pi f t + phase); zero here
  theta_phase_deg: 0.0           # unused while the amplitude is zero
  body_pitch_deg: 45.0           # chi = 45 deg in hover (thesis section 2.2.1)
  stroke_plane_deg: 0.0          # stroke plane horizontal in hover (thesis section 2.2.1)

dynamics:                        # nonlinear wing-body dynamics (eq. 2.37-2.46), flap_ros/core/dynamics.py
  steps_per_stroke: 100          # fixed-step RK4 steps per wingbeat
  max_body_rate_rad_s: 5000.0    # a body rate above this stops the integration (diverged)
  max_wing_rate_rad_s: 2.0e5     # hinge-angle rate bound
  max_speed_m_s: 100.0           # body speed bound
  amplitude_min_ratio: 0.1       # command limits of section 5.3.3: amplitude within [0.1, 1.2] of hover
  amplitude_max_ratio: 1.2       # (section 5.3.3)
  mean_positional_max_deg: 20.0  # |change of mean positional angle| <= 20 deg
  hinges:                        # per wing and angle: prescribed (eq. 2.45-2.46), spring (2.47-2.48), ...
    left:
      phi: {mode: prescribed}    # active stroke, kinematics imposed
      theta: {mode: prescribed}  # elevation imposed (zero in the baseline hover)
      eta: {mode: prescribed}    # the right wing mirrors the left when 'right' is omitted

hover_trim_file: hover_trim.yaml  # offsets of the hover system identification (section 5.2.3), written by
                                  # `flap-ros trim --hover --write`; applied as the default hover state

cdam:
  variant: thesis                # five-term normal-force CDAM of eq. 2.12-2.23 ('extended' adds chordwise terms)
  coefficients_file: cdam_coefficients.yaml   # written by `flap-ros cdam fit` (relative to this folder)
