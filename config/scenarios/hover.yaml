# Scenario hover (flap_ros.core.scenario; strict schema, see its module docstring).
# Times are in wing strokes (primary; stroke n starts at n T, T = 1/139 s for the bumblebee) unless a
# key ends in _s. Frames: world W x forward, y left, z up; body B x head, y left, z dorsal.
# No perturbation: the trimmed hover under the controller for 100 strokes (~0.72 s), as the thesis'
# Fig. 5.7 ("trimmed state of a hovering bumblebee up to 100 stroke cycles"). The run starts on the
# periodic hover (start: periodic, flap_ros.core.periodic_hover), so from one stroke to the next
# nothing moves: the flapping leaves only its periodic oscillation within each stroke (x, z, pitch).

name: hover
description: >-
  Trimmed hover under the hierarchical PD controller for 100 strokes, no perturbation.
source: "Thesis (Chiba 2021) section 5.3.2, Fig. 5.7 (trimmed state of a hovering bumblebee); issue 5"
strokes: 100
seed: 0
events: []
