# Scenario turbulence (flap_ros.core.scenario; strict schema, see its module docstring).
# Times are in wing strokes (primary; stroke n starts at n T, T = 1/139 s for the bumblebee) unless a
# key ends in _s. Frames: world W x forward, y left, z up; body B x head, y left, z dorsal.
# Seeded Dryden turbulence (MIL-F-8785C forms; flap_ros.core.gusts.DrydenTurbulence) on a 0.5 m/s
# breeze from behind (air moving toward +x). Scale lengths and intensities are our insect-scale
# choice (0.1 m, 0.1 m/s on all axes: 20 % turbulence intensity; correlation time L/V = 0.2 s, about
# 28 strokes), not MIL values (its low-altitude model starts at 10 ft and gives scale lengths of tens
# of metres). The PD controller has no integral action, so the steady breeze leaves a position
# offset; the turbulence adds a random walk around it. Not a thesis case.

name: turbulence
description: >-
  Hover in a 0.5 m/s breeze with seeded Dryden turbulence (sigma 0.1 m/s, L 0.1 m) for 300 strokes.
source: "docs/model.md Perturbations (seeded Dryden-type turbulence); parameters flap_ros.core.gusts.DRYDEN_DEFAULTS"
strokes: 300
seed: 0
events:
  - kind: dryden
    sigma_m_s: [0.1, 0.1, 0.1]
    length_m: [0.1, 0.1, 0.1]
    mean_wind_W_m_s: [0.5, 0.0, 0.0]
    dt_s: 1.0e-3
