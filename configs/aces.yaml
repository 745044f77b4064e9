# ACES3 (Austin) raw bag: sensor facts only; every other key keeps the default (configs/default.yaml).
# The bag stores 180 beams with angle_increment = 180°/(n-1) = 1.0056°, written by the converter. The
# relation metric supports a true spacing of 1.0° from -90° (benchmarks/radish.py --beam-spacing:
# full pipeline 0.152 m / 0.386° with 1.0° against 0.242 m / 0.515° with the stored spacing).
sensor:
  beam_spacing_deg: 1.0
