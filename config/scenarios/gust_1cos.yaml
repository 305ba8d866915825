# Scenario gust_1cos (flap_ros.core.scenario; strict schema, see its module docstring).
# Times are in wing strokes (primary; stroke n starts at n T, T = 1/139 s for the bumblebee) unless a
# key ends in _s. Frames: world W x forward, y left, z up; body B x head, y left, z dorsal.
# A discrete "1-cos" headwind gust (full wave, CS/FAR-25 shape; flap_ros.core.gusts.OneMinusCosineGust)
# at stroke 20 of a run started on the periodic hover (see kick_vx.yaml). Not a thesis
# case (the thesis perturbs velocities, not the air): our choice, in the range of the gusts bumblebees meet outdoors. The air moves toward -x (from the
# insect's front: a headwind for a bee facing +x), peak 0.5 m/s at stroke 25, over 10 strokes
# (72 ms: about the thesis' 10-stroke attitude recovery, so the controller works during the gust).
# 150 strokes after the gust for x (the slow indirect loop) to return.

name: gust_1cos
description: >-
  Controlled hover, then a 1-cos headwind gust (peak 0.5 m/s toward -x, 10 strokes long) starting
  at stroke 20; the air velocity enters the aerodynamics.
source: "docs/model.md Perturbations (1-cos discrete gust); gust shape as CS/FAR-25 (full wave); magnitude our choice"
strokes: 180
seed: 0
events:
  - kind: gust_1cos
    at_stroke: 20
    duration_strokes: 10
    amplitude_m_s: 0.5
    direction_W: [-1.0, 0.0, 0.0]
