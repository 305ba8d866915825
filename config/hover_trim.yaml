# Hover trim (thesis section 5.2.3), written by `flap-ros trim --hover --write`; applied by
# flap_ros.core.params.InsectParams.hover() as the default hover state. Regenerate, do not edit.
provenance:
  written_by: flap-ros trim --hover --write
  written_at: '2026-12-14T18:57:31+00:00'
  method: 'section 5.2.3: CMA-ES (pycma) on the normalised cost of eq. 2.36, polished by scipy least_squares;
    cycle-averaged CDAM (flap_ros/flight/cycle.py)'
  samples_per_wingbeat: 128
  cdam_coefficients_file: cdam_coefficients.yaml
base:
  frequency_hz: 139.0
  phi_amplitude_deg: 136.0
  phi_mean_deg: -20.0
  eta_mean_deg: 90.0
  eta_amplitude_deg: 100.0
  body_pitch_deg: 45.0
  stroke_plane_deg: 0.0
  cdam_variant: thesis
  cdam_coefficients_sha256: a744d654b0f6eb1b4df72f70e2280e8084de7512bc489ea322cb92bd26abf1b5
offsets:
  amplitude_deg: -1.0367274049466053
  mean_positional_deg: 0.4747159391463858
  mean_feathering_deg: -0.17379183897264153
residual:
  force_rel: 7.33711475027922e-15
  moment_rel: 3.222429292255673e-14
