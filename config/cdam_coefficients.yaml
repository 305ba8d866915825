# CDAM coefficients fitted by flap-ros cdam fit (flap_ros/fit/cdam_fit.py).
# Computed from the CFD case(s) named under provenance; regenerate rather than edit.
provenance:
  written_by: flap-ros cdam fit --cfd ../shared/data/cfd_bumblebee_forward_wabbit --out config/cdam_coefficients.yaml
  written_at: '2026-12-20T19:07:24+00:00'
  cfd_cases: [../shared/data/cfd_bumblebee_forward_wabbit]
  data_origin: adaptive-cfd/QSM-insects example_CFD_data (commit 6b1ef030), WABBIT solver; tethered bumblebee
    BB1, forward flight 2.5 m/s, Engels et al. PRL 2016 kinematics
  method: least squares eq. 2.33-2.34 on the wing-normal CFD force of both wings (trapezoid weights),
    extended terms by separate linear least squares
  train_wingbeats: [2]
  test_wingbeats: [3]
  n_elements: 40
  velocity_dependence: none (a single flight velocity was fitted)
  flight_velocity_B_hat: [1.134, -0.0, -0.517]
  units_note: coefficients are dimensionless; flight_velocity_B_hat is in units of R f
models:
  thesis:
    coefficients: {C_T: 1.5195000625861743, C_R: 2.2379097189213173, C_D: 2.471419739486828, C_rd: 4.489413813702438,
      A_1: 0.4189177194893574, A_2: 0.4405770567732104, variant: thesis}
    test:
      r2_normal_force: {right: 0.9851474692831805, left: 0.9864740073306862}
      r2_feathering_moment: {right: -0.00011477781993174396, left: -0.00016110900377097614}
      mean_force_rel_error: 0.21465659342538174
      mean_normal_force_rel_error: 0.04515372379643905
      mean_power_rel_error: 0.4322622391957852
  extended:
    coefficients: {C_T: 1.5195000625861743, C_R: 2.2379097189213173, C_D: 2.471419739486828, C_rd: 4.489413813702438,
      A_1: 0.4189177194893574, A_2: 0.4405770567732104, variant: extended, cp_d0: 0.3279410937217642, cp_d1: 0.17205890627823578,
      C_tan: 0.163713364784585, C_tan_rot: 0.03528423487713526, C_m_rd: 2.343556181155205, C_m_am: 0.7014450239561352}
    test:
      r2_normal_force: {right: 0.9851474692831805, left: 0.9864740073306862}
      r2_feathering_moment: {right: 0.9752344345299746, left: 0.9773602536841905}
      mean_force_rel_error: 0.032699914551959114
      mean_normal_force_rel_error: 0.04515372379643905
      mean_power_rel_error: 0.036627181639524026
kriging: null
