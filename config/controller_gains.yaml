# Controller gains (thesis eq. 5.29, 5.32) written by `flap-ros design tune`; loaded by the
# controller node (flap_ros/core/controller.py). Regenerate, do not edit.
# `flap-ros design tune --gains config/controller_gains_sampled.yaml --objective all --evaluations 600 --seed 1`:
# the modal structure of the start gains kept (their provenance is in `source` below), their twelve
# numbers tuned on the nodes' loop (control/flown_tuning.py). Flown for the six small kicks: worst restoring time
# of z/roll/pitch/yaw 25.9 strokes, of x/y 45.9 strokes (the start: 34.7 strokes, 50.9 strokes).
layout: six_dof
state_convention: body_flu
units: thesis_nondimensional
source: 'flap-ros design tune --gains config/controller_gains_sampled.yaml --objective all --evaluations 600 --seed
  1 (2026-12-15T02:11:04+00:00): the modal (k, tau) and indirect gains of [flap-ros design pd --loop sampled (2026-12-14T23:07:02+00:00):
  started from the continuous-time design [hover trim residual |F|/W 6.7e-15, |M|/(W R) 7.3e-15; six-DoF linearization
  of the cycle-averaged CDAM (thesis) at the trimmed hover, 256 samples/wingbeat, step study converged; modal design
  by the restoring criterion, direct delay 1 stroke(s), indirect latency 3 strokes]; modal (k, tau) in its modal
  structure (P, W) and the indirect gains re-designed for the sampled loop (per-stroke command, readings 1/1 stroke(s)
  old; plant ''identified'') by CMA-ES (seed 1, 3003 evaluations, objective ''all'', design band 4 %); predicted
  worst restoring time z/roll/pitch/yaw 20.5 strokes, x/y 33.4 strokes] tuned by CMA-ES (605 evaluations) on the
  restoring times of the nodes'' loop flown in one process (control/flown_tuning.py); flown worst restoring time
  z/roll/pitch/yaw 25.9 strokes, x/y 45.9 strokes'
direct:
  K_position:
  - [0.8338772075328358, -1.1071324185288996e-17, -0.04193674686748796, 3.830329436910343e-17]
  - [-0.07634572288989235, 6.849989100840236e-16, -0.847638903787864, -4.780144552821561e-15]
  - [4.0995946228780896e-15, -0.4237557910279832, 9.298095157661714e-16, 1.1143238495853052]
  - [1.498211223621918e-15, -0.3209897455764069, -9.886750902659862e-16, -0.5063354762873749]
  K_rate:
  - [95.00290230135762, -2.778989540801857e-17, -0.16263130609360835, 4.459410379240914e-17]
  - [-4.258430098967218, 4.005241144669008e-14, -46.13679659328581, -3.547130580928643e-13]
  - [4.929866933680683e-13, -19.12761030199074, 8.281306028922473e-14, 83.35498178549213]
  - [1.9631843957512678e-13, -9.705084504220682, -5.237976967138086e-14, -28.604422505734686]
  rate_delay_strokes: 1.0
indirect:
  x: {k: -0.11833598601268568, tau: 243.93911375276676}
  y: {k: -0.17637160954652017, tau: 244.1325444729797}
  latency_strokes: 3.0
limits: {desired_attitude_max_deg: 15.0}
