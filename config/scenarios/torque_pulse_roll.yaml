# Scenario torque_pulse_roll (flap_ros.core.scenario; strict schema, see its module docstring).
# Times are in wing strokes (primary; stroke n starts at n T, T = 1/139 s for the bumblebee) unless a
# key ends in _s. Frames: world W x forward, y left, z up; body B x head, y left, z dorsal.
# An external roll torque pulse of 5 ms about the body x axis, like the magnetic pulse that perturbs
# fruit flies in roll (thesis chapter 4, section 4.5.1, after Beatus et al. 2015: "lasts about 5 ms").
# Magnitude (our choice): the angular impulse of the small roll kick, I_xx * 5 rad/s with the body's
# I_xx = 2.2e-9 kg m^2 (Table 2.1): 1.1e-8 N m s, i.e. 2.2e-6 N m for 5 ms. (The wings add about 10 %
# to the roll inertia and damping acts during the pulse, so the roll rate reached is a bit below
# 5 rad/s.) The pulse starts at stroke 20 of a run started on the periodic hover (see kick_vx.yaml) and spans
# ~0.7 stroke; 150 strokes follow.

name: torque_pulse_roll
description: >-
  Controlled hover, then an external roll torque of 2.2e-6 N m (body x) for 5 ms from stroke 20
  (angular impulse 1.1e-8 N m s, the small roll kick's); the controller restores hover.
source: "Thesis (Chiba 2021) chapter 4, section 4.5.1 (5 ms magnetic roll pulse, Beatus et al. 2015); magnitude matched to Fig. 5.9c's 5 rad/s"
strokes: 170
seed: 0
events:
  - kind: wrench_pulse
    at_stroke: 20
    duration_s: 0.005
    torque_B_N_m: [2.2e-6, 0.0, 0.0]
