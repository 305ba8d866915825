# Controller gains (thesis eq. 5.29, 5.32) written by `flap-ros design pd`; loaded by the
# controller node (flap_ros/core/controller.py). Regenerate, do not edit.
# `flap-ros design pd --loop sampled --plant identified --objective all --structure modal --design-band 0.04 --evaluations 3000 --seed 1`: gains for the loop the
# nodes run (control/sampled_loop/). Predicted there for the six small kicks: worst restoring time
# of z/roll/pitch/yaw 20.5 strokes, of x/y 33.4 strokes (the continuous-time design: 58.5 strokes, 47.3 strokes).
layout: six_dof
state_convention: body_flu
units: thesis_nondimensional
source: 'flap-ros design pd --loop sampled (2026-12-14T23:07:02+00:00): started from the continuous-time design
  [hover trim residual |F|/W 6.7e-15, |M|/(W R) 7.3e-15; six-DoF linearization of the cycle-averaged CDAM (thesis)
  at the trimmed hover, 256 samples/wingbeat, step study converged; modal design by the restoring criterion, direct
  delay 1 stroke(s), indirect latency 3 strokes]; modal (k, tau) in its modal structure (P, W) and the indirect
  gains re-designed for the sampled loop (per-stroke command, readings 1/1 stroke(s) old; plant ''identified'')
  by CMA-ES (seed 1, 3003 evaluations, objective ''all'', design band 4 %); predicted worst restoring time z/roll/pitch/yaw
  20.5 strokes, x/y 33.4 strokes'
direct:
  K_position:
  - [0.872173455681378, -1.1608200121863292e-17, -0.04265619882930111, 4.218401583761244e-17]
  - [-0.0786913346924368, 6.082036335220122e-16, -0.8733825728986628, -4.0462175246794016e-15]
  - [4.317165019522229e-15, -0.41183466885919995, 7.738603049383925e-16, 0.9614539337971891]
  - [1.5724860041669516e-15, -0.32954601698232494, -9.688363330162933e-16, -0.4709556029513119]
  K_rate:
  - [116.3223855538314, 1.360670782170436e-16, 0.6074030646988178, -2.677751479126644e-16]
  - [-4.43821843683676, 2.972744822700682e-14, -47.676672302171816, -2.8086069690896694e-13]
  - [6.108417279022738e-13, -15.513718842745572, 7.1690604008335e-14, 68.66689981759191]
  - [2.4432836472442836e-13, -7.717949036096454, -4.712640624908727e-14, -23.384496818927314]
  rate_delay_strokes: 1.0
indirect:
  x: {k: -0.1289630222435056, tau: 239.13201612080564}
  y: {k: -0.18876316431522291, tau: 221.95921953169184}
  latency_strokes: 3.0
limits: {desired_attitude_max_deg: 15.0}
