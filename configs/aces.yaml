# Sensor facts of the ACES3 (Austin) log: a per-log config states nothing else (no tuned parameters).
# The bag does not record its beams' timing (time_increment 0). The benchmark's robots carried SICK LMS 2xx
# scanners (assumed; the log does not name it), whose mirror turns at 75 Hz: the 180° field is swept in
# half a turn, 1/150 s. Knowing it, the pipeline removes the motion during each sweep (de-skewing).
sensor:
  scan_duration: 0.00667
