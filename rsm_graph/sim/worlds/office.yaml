name: office
description: >-
  24 m x 16 m office floor: a 2 m corridor with four rooms north and three rooms south, desks and
  cabinets, doors that open and close, people in the corridor and a group leaving a meeting room.
segments:
  - [0, 0, 24, 0]
  - [24, 0, 24, 16]
  - [24, 16, 0, 16]
  - [0, 16, 0, 0]
  # corridor north wall (y = 9) with 1 m doorways at x = 2.5, 8.5, 14.5, 20.5
  - [0, 9, 2, 9]
  - [3, 9, 8, 9]
  - [9, 9, 14, 9]
  - [15, 9, 20, 9]
  - [21, 9, 24, 9]
  # corridor south wall (y = 7) with doorways at x = 4, 12, 20
  - [0, 7, 3.5, 7]
  - [4.5, 7, 11.5, 7]
  - [12.5, 7, 19.5, 7]
  - [20.5, 7, 24, 7]
  # room partitions
  - [6, 9, 6, 16]
  - [12, 9, 12, 16]
  - [18, 9, 18, 16]
  - [8, 0, 8, 7]
  - [16, 0, 16, 7]
boxes:
  - [3, 13.5, 1.6, 0.8, 0]     # desks and cabinets
  - [4.8, 11, 0.6, 1.2, 0]
  - [9, 14, 2.4, 1.0, 0]        # meeting table
  - [15, 12.5, 1.6, 0.8, 90]
  - [16.5, 15.4, 2.0, 0.5, 0]
  - [21, 13, 1.6, 0.8, 30]
  - [2, 2, 1.6, 0.8, 0]
  - [6.5, 4.5, 0.6, 1.6, 0]
  - [12, 2.5, 3.0, 1.2, 0]
  - [19, 3, 1.6, 0.8, -20]
  - [22.8, 5, 0.8, 1.6, 0]
circles:
  - [10.5, 12, 0.3]
  - [14, 3.5, 0.35]
route:
  - [1.5, 8]
  - [8.5, 8]
  - [8.5, 12]
  - [8.5, 8]
  - [20, 8]
  - [20, 4]
  - [20, 8]
  - [23, 8]
  - [12, 8]
  - [12, 4.5]
  - [12, 8]
  - [1.5, 8]
movers:
  - {kind: person, path: [[1, 8.4], [23, 8.4]], speed: 1.1, phase: 6}
  - {kind: person, path: [[23, 7.6], [1, 7.6]], speed: 1.3, phase: 0}
  - {kind: door, hinge: [14, 9], length: 1.0, closed_deg: 0, open_deg: 90, period: 20, phase: 0}
  - {kind: door, hinge: [3.5, 7], length: 1.0, closed_deg: 0, open_deg: -90, period: 26, phase: 8}
  - {kind: crowd, path: [[8.5, 13], [8.5, 9.5], [15, 8.2], [23, 8.2]], speed: 0.9, count: 6, spread: [1.5, 1.0], start: 15, end: 45}
