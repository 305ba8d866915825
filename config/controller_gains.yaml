# Controller gains (thesis eq. 5.29, 5.32) written by `flap-ros design pd`; loaded by the
# controller node (flap_ros/core/controller.py). Regenerate, do not edit.
# Modal closed-loop time constants (strokes): 2.41, 2.38, 2.31, 2.00; indirect x, y: 7.10, 7.14
layout: six_dof
state_convention: body_flu
units: thesis_nondimensional
source: 'flap-ros design pd (2026-12-14T21:15:16+00:00): hover trim residual |F|/W 6.7e-15, |M|/(W R) 7.3e-15; six-DoF
  linearization of the cycle-averaged CDAM (thesis) at the trimmed hover, 256 samples/wingbeat, step study converged;
  modal design by the restoring criterion, direct delay 1 stroke(s), indirect latency 3 strokes'
direct:
  K_position:
  - [1.7033295068297343, -1.3382146262312044e-19, -0.0028121295030373835, -3.5013459240998237e-20]
  - [-0.07625062176280116, 8.263106507430181e-16, -0.8260640427888628, -6.5524165860833095e-15]
  - [8.769884016912189e-15, -0.42235101550686094, 1.5184707222469585e-15, 1.5057156217376826]
  - [3.44351208560561e-15, -0.2627496258269638, -9.717804006101984e-16, -0.5733720968451506]
  K_rate:
  - [118.58833514229815, 7.738821387259679e-19, -0.0015212526409548962, -8.538676440635593e-19]
  - [-5.121810364562938, 4.2947626648343284e-14, -55.38893073692875, -3.979013735472364e-13]
  - [6.184592968644222e-13, -20.436911424950075, 9.469171744158592e-14, 94.82675457479093]
  - [2.4736722682116474e-13, -9.534954146570561, -6.037601268645929e-14, -31.56527816559255]
  delay_strokes: 1.0
indirect:
  x: {k: -0.16606282805829878, tau: 197.91684423812734}
  y: {k: -0.23111708551054244, tau: 201.07591010086114}
  latency_strokes: 3.0
limits: {desired_attitude_max_deg: 15.0}
