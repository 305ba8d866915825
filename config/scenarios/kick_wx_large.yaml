# Scenario kick_wx_large (flap_ros.core.scenario; strict schema, see its module docstring).
# Times are in wing strokes (primary; stroke n starts at n T, T = 1/139 s for the bumblebee) unless a
# key ends in _s. Frames: world W x forward, y left, z up; body B x head, y left, z dorsal.
# The kick comes after 150 strokes of controlled hover. The run starts at rest with the trimmed
# kinematics. Measured in the nodes' loop (run_closed_loop), the start-up transient moves x by
# -4.1 mm, z by -0.08 mm and pitch by +1 deg; x still moves 12 um between strokes 60 and 100 (the
# slow indirect loop) and less than 0.2 um after stroke 100. With the kick at stroke 60 (before),
# that drift was more than 5 % of the x, z and pitch peaks of the lateral kicks, and the bag alone
# (`flap-ros sim`'s summary, `flap-ros analyze BAG`) read them "not restored"; from stroke 150 the
# hover is steady and the bag alone gives what the comparison with the hover run gives
# (`--baseline HOVER_BAG`). (The thesis' "periodic state after several stroke cycles", Fig. 5.7,
# holds for z and the attitude.) The run lasts 150 strokes after the kick: z and the attitude
# should be restored within 10 strokes, x and y within 100 (issue 5 targets; the thesis reports x,
# y stable "up to more than 50 stroke cycles"), with margin to see them settle.
# Magnitude: 5 rad/s (section 5.3.2). The thesis kicks "along b_x, b_y, b_z" without signs (and its
# b_x points to the tail, ours to the head); we kick about +x, +y, +z of our body frame.
# Large case: ten times the small one, 50 rad/s (section 5.3.3).

name: kick_wx_large
description: >-
  Controlled hover, then a large (10x) angular-velocity kick of 50 rad/s about the body x axis
  (roll) at stroke 150; the hierarchical PD controller restores hover.
source: "Thesis (Chiba 2021) section 5.3.3, Fig. 5.11c (perturbation along b_x); issue 5"
strokes: 300
seed: 0
events:
  - kind: angular_velocity_kick
    at_stroke: 150
    delta_w_B_rad_s: [50.0, 0.0, 0.0]
