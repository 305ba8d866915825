# Scenario kick_vz (flap_ros.core.scenario; strict schema, see its module docstring).
# Times are in wing strokes (primary; stroke n starts at n T, T = 1/139 s for the bumblebee) unless a
# key ends in _s. Frames: world W x forward, y left, z up; body B x head, y left, z dorsal.
# The run starts on the periodic hover of the controlled insect (start: periodic, the default;
# flap_ros.core.periodic_hover: the stroke-boundary state the controlled hover returns to after every
# stroke), so the kick at stroke 20 meets the hover, not a start-up transient (from rest, the start-up
# moved x by 4 mm over the first hundred strokes: the kick came at stroke 20 before issue 16). The run
# lasts 150 strokes after the kick: z and the attitude should be restored within 10 strokes, x and y
# within 100 (issue 5 targets; the thesis reports x, y stable "up to more than 50 stroke cycles"),
# with margin to see them settle.
# Magnitude: "about 0.03 m/s (0.025 U_ref)" (section 5.3.2). The two do not agree with Table 2.1's
# U_ref = 10.05 m/s (0.025 U_ref = 0.25 m/s); 0.03 m/s as printed (and as issue 5 asks) is used.
# Direction and sign: the thesis shows forward, lateral and vertical kicks without signs; we kick
# along +x (forward), +y (left), +z (up) of the world frame.

name: kick_vz
description: >-
  Controlled hover, then a small vertical (upward) velocity kick of 0.03 m/s (world frame) at stroke 20;
  the hierarchical PD controller restores hover.
source: "Thesis (Chiba 2021) section 5.3.2, Fig. 5.8c (vertical (upward) perturbation); issue 5"
strokes: 170
seed: 0
events:
  - kind: velocity_kick
    at_stroke: 20
    delta_v_m_s: [0.0, 0.0, 0.03]
    frame: world
