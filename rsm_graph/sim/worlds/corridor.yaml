name: corridor
description: >-
  A 60 m x 2.4 m corridor with plain walls: away from its ends the scans constrain nothing along it
  (the degenerate case for scan matching). One person walks it.
segments:
  - [0, 0, 60, 0]
  - [60, 0, 60, 2.4]
  - [60, 2.4, 0, 2.4]
  - [0, 2.4, 0, 0]
route:
  - [2, 1.2]
  - [58, 1.2]
  - [2, 1.2]
movers:
  - {kind: person, path: [[58, 1.8], [2, 1.8]], speed: 1.2, phase: 0}
