# Inputs of thesis Table 4.1 (chapter 4, delayed PD control) per species and axis.
# Nondimensional as in section 4.2: time in stroke periods T; c+ = c T / I, dt+ = dt / T,
# kp+ = beta kp T^2 / I, lam+ = kd / (T kp).
# Only inputs live here (aerodynamic damping, delay, experimentally fitted gains). The optimal gains of
# Table 4.1 (kp+CL, lam+CL, kp+RT, lam+RT) are outputs of flap_ros.control.delayed_pd, never stored.
# Loaded strictly by flap_ros.control.delayed_pd.load_species (unknown keys are errors).
cases:
  fruit_fly_roll:
    species: Drosophila melanogaster
    axis: roll
    c_plus: 0.46
    dt_plus: 0.96
    kp_plus_measured: 0.2964
    lam_plus_measured: 1.863
    source: >-
      Beatus, T., Guckenheimer, J. M., Cohen, I. (2015), Controlling roll perturbations in fruit flies,
      J. R. Soc. Interface 12(105): 20150075 (thesis eq. 4.16-4.17: beta = 2e4 s^-2, kp = 0.7,
      kd = 6e-3 s, dt = 4.4e-3 s, T = 4.6e-3 s)
  fruit_fly_yaw:
    species: Drosophila melanogaster
    axis: yaw
    c_plus: 0.75
    dt_plus: 2.5
    kp_plus_measured: 0.169
    lam_plus_measured: 1.822
    source: >-
      Ristroph, L., Bergou, A. J., et al. (2010), yaw perturbation of fruit flies (PNAS), as cited in
      thesis section 4.5.2
  honeybee:
    species: Apis mellifera
    axis: unspecified
    c_plus: 0.0098
    dt_plus: 4.9
    source: >-
      Ristroph, L., Ristroph, G., et al. (2013); Vance, J. T., Faruque, I., et al. (2013), as cited in
      thesis section 4.5.4 (no fitted gains in Table 4.1)
    note: the thesis does not name the rotation axis of this case
  hummingbird:
    species: Eugenes fulgens (magnificent hummingbird)
    axis: unspecified
    c_plus: 0.426
    dt_plus: 0.756
    source: >-
      Cheng, B., Tobalske, B. W., et al. (2016); Liu, P., Cheng, B. (2017), as cited in thesis
      section 4.5.4 (no fitted gains in Table 4.1)
    note: the thesis does not name the rotation axis of this case

# Coupled pitch / forward model of section 4.6.2 (eq. 4.20-4.24), SI inputs as printed there.
hawkmoth:
  species: Manduca sexta
  source: >-
    Cheng, B., Deng, X., Hedrick, T. L. (2011), evasive pitch-up manoeuvre of hawkmoths, as cited in
    thesis section 4.6.2
  inertia_kg_m2: 267.0e-9
  mass_kg: 1.42e-3
  m_theta_N_m_s: 1329.0e-9     # printed with unit "mNs"; c+ = M_theta T / I = 0.172 (Table 4.1) fixes N m s
  kx_theta_N_s: 69.0e-6
  kx_N_s_per_m: 7.2e-3
  period_s: 0.0345
  dt_angle_plus: 1.0           # section 4.6.2 text and the footnote of Table 4.1: proportional feedback
  dt_rate_plus: 0.25           # derivative feedback (Table 4.1 prints "0.251**" in the dt+ column)
  c_plus_table: 0.172
  kp_plus_measured: 0.561
  lam_plus_measured: 2.231
  note: sin(theta - theta0) is linearised as in the thesis; g = 9.81 m/s^2
