# Scenario kick_wx (flap_ros.core.scenario; strict schema, see its module docstring).
# Times are in wing strokes (primary; stroke n starts at n T, T = 1/139 s for the bumblebee) unless a
# key ends in _s. Frames: world W x forward, y left, z up; body B x head, y left, z dorsal.
# The run starts on the periodic hover of the controlled insect (start: periodic, the default;
# flap_ros.core.periodic_hover: the stroke-boundary state the controlled hover returns to after every
# stroke), so the kick at stroke 20 meets the hover, not a start-up transient (from rest, the start-up
# moved x by 4 mm over the first hundred strokes: the kick came at stroke 20 before issue 16). The run
# lasts 150 strokes after the kick: z and the attitude should be restored within 10 strokes, x and y
# within 100 (issue 5 targets; the thesis reports x, y stable "up to more than 50 stroke cycles"),
# with margin to see them settle.
# Magnitude: 5 rad/s (section 5.3.2). The thesis kicks "along b_x, b_y, b_z" without signs (and its
# b_x points to the tail, ours to the head); we kick about +x, +y, +z of our body frame.

name: kick_wx
description: >-
  Controlled hover, then a small angular-velocity kick of 5 rad/s about the body x axis
  (roll) at stroke 20; the hierarchical PD controller restores hover.
source: "Thesis (Chiba 2021) section 5.3.2, Fig. 5.9c (perturbation along b_x); issue 5"
strokes: 170
seed: 0
events:
  - kind: angular_velocity_kick
    at_stroke: 20
    delta_w_B_rad_s: [5.0, 0.0, 0.0]
