# Controller gains (thesis eq. 5.29, 5.32) written by `flap-ros design pd`; loaded by the
# controller node (flap_ros/core/controller.py). Regenerate, do not edit.
# `flap-ros design pd --loop sampled --plant averaged --objective all --evaluations 3000 --seed 1`: modal gains for the loop the
# nodes run (analysis/sampled_loop.py). Predicted there for the six small kicks: worst restoring time
# of z/roll/pitch/yaw 22.7 strokes, of x/y 46.9 strokes (the continuous-time design: 52.7 strokes, 38.2 strokes).
layout: six_dof
state_convention: body_flu
units: thesis_nondimensional
source: 'flap-ros design pd --loop sampled (2026-12-14T21:56:24+00:00): modal structure (P, W) of the continuous-time
  design [hover trim residual |F|/W 6.7e-15, |M|/(W R) 7.3e-15; six-DoF linearization of the cycle-averaged CDAM
  (thesis) at the trimmed hover, 256 samples/wingbeat, step study converged; modal design by the restoring criterion,
  direct delay 1 stroke(s), indirect latency 3 strokes]; modal (k, tau) and indirect gains re-designed for the sampled
  loop (per-stroke command, readings 1/1 stroke(s) old; plant ''averaged'') by CMA-ES (seed 1, 3003 evaluations,
  objective ''all''); predicted worst restoring time z/roll/pitch/yaw 22.7 strokes, x/y 46.9 strokes'
direct:
  K_position:
  - [1.1446999888516374, -7.9037319363653e-18, -0.02842951140099958, 2.938979839404335e-17]
  - [-0.07677300483220956, 5.590079749565722e-16, -0.84516623465094, -4.230429958515189e-15]
  - [5.833057433782292e-15, -0.35228215895540654, 8.906738148670555e-16, 1.019199021471445]
  - [2.233006778769813e-15, -0.2534159304159977, -9.098825831312191e-16, -0.4370779041618969]
  K_rate:
  - [71.85795357313464, -5.533886367790408e-16, -1.8715521572093698, 1.9607453261292148e-15]
  - [-4.902983290614637, 2.4544925623264447e-14, -54.00455025877306, -2.6050419959170796e-13]
  - [3.735117324446449e-13, -13.615018189972464, 5.5420472918803376e-14, 66.46770620196497]
  - [1.4877213728518654e-13, -5.875408338389895, -5.5043938858732584e-14, -21.601678794752335]
  delay_strokes: 1.0
indirect:
  x: {k: -0.09253763738592743, tau: 316.02811496141936}
  y: {k: -0.15488845285842054, tau: 242.74262769764968}
  latency_strokes: 3.0
limits: {desired_attitude_max_deg: 15.0}
