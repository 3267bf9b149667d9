# lab-block: the EARLIER reconstruction of the paper's laboratory warehouse, kept
# unchanged because the evaluation's model selection was made on it: the simulated
# suite's training world 'lab' (aislemind.evaluation._suite.SUITE_WORLDS) is built on
# this geometry so that its worlds, legs and figures stay as they were when the
# defaults were chosen. The built-in 'lab' layout is now a closer reading of the paper
# (twelve racks with aisles between them); use that one for the lab scenarios and demo.
#
# The original header follows.
#
# The laboratory warehouse of Petkovic et al., Section 5 (Swisslog's lab, HoloLens
# experiments). RECONSTRUCTED GEOMETRY: the paper publishes only the node names
# and the story of the experiment, not the floorplan. What is kept from the paper:
# twelve racks; ground nodes R (walkable) and S (under racks); picking station P
# and queue node R100; start R32; goals in front of racks at R117 (purple),
# R17 (brown) and R108 (cyan; the paper's figure calls it R109, which is the next
# node east); a robot parked at R15; a robot that drives out of its bay, reaches
# the top aisle at R107 and turns right towards R101 -- onto the worker's first,
# shortest path from R32 to R117 (top aisle, then down the east lane). The only
# other way round is the long one: west lane, bottom aisle (past the niche with
# R17 at R103, then R104 ... R108, R109), east lane.
#
#   y=15 +------------------------------------------------------+
#        | R32  R31  R30  R29  R28  R107  R101  R110       R111 |  top aisle
#        |     [rack][rack][rack][rack][bay ][rack][rack]  R117 |
#        |     [      fenced robot storage zone         ]  R112 |
#        |     [bay ][rack][niche][rack][rack][rack][rack] R114 |
#        | P   R16  R102 R103  R104 R105  R108  R109       R115 |  bottom aisle
#   y=0  +------------------------------------------------------+
#        x=0                                                 x=20
#
# Racks are 2.0 m x 2.2 m; aisles and lanes about 3 m wide. Coordinates in metres.
name: lab-block
resolution: 0.05
outline: [[0, 0], [20, 0], [20, 15], [0, 15]]
racks:
  # upper row (y 10.0 .. 12.2), a robot bay at x 11..13
  - {id: A1, x: 4.0, y: 11.1, width: 2.0, depth: 2.2}
  - {id: A2, x: 6.0, y: 11.1, width: 2.0, depth: 2.2}
  - {id: A3, x: 8.0, y: 11.1, width: 2.0, depth: 2.2}
  - {id: A4, x: 10.0, y: 11.1, width: 2.0, depth: 2.2}
  - {id: A5, x: 14.0, y: 11.1, width: 2.0, depth: 2.2}
  - {id: A6, x: 16.0, y: 11.1, width: 2.0, depth: 2.2}
  # lower row (y 2.8 .. 5.0), the parking bay R15 at x 3..5, the niche R17 at x 7..9
  - {id: B1, x: 6.0, y: 3.9, width: 2.0, depth: 2.2}
  - {id: B2, x: 10.0, y: 3.9, width: 2.0, depth: 2.2}
  - {id: B3, x: 12.0, y: 3.9, width: 2.0, depth: 2.2}
  - {id: B4, x: 14.0, y: 3.9, width: 2.0, depth: 2.2}
  - {id: B5, x: 16.0, y: 3.9, width: 2.0, depth: 2.2}
  # one rack inside the fenced storage zone, being carried by the robots
  - {id: C1, x: 10.0, y: 7.5, width: 2.0, depth: 2.2}
obstacles:
  # the fenced robot storage zone between the rows (workers do not enter it)
  - [[3.0, 5.0], [17.0, 5.0], [17.0, 10.0], [3.0, 10.0]]
network:
  nodes:
    # west lane (x 1.5) and the picking station in the south-west corner
    - {id: P, x: 1.5, y: 1.4, kind: P}
    - {id: R100, x: 1.5, y: 4.0}
    - {id: R20, x: 1.5, y: 7.5}
    - {id: R21, x: 1.5, y: 10.5}
    - {id: R32, x: 1.5, y: 13.6}
    # top aisle (y 13.6)
    - {id: R31, x: 4.0, y: 13.6}
    - {id: R30, x: 6.0, y: 13.6}
    - {id: R29, x: 8.0, y: 13.6}
    - {id: R28, x: 10.0, y: 13.6}
    - {id: R107, x: 12.0, y: 13.6}
    - {id: R101, x: 14.0, y: 13.6}
    - {id: R110, x: 16.0, y: 13.6}
    - {id: R111, x: 18.5, y: 13.6}
    # the robot bay in the upper row
    - {id: R106, x: 12.0, y: 11.0}
    # east lane (x 18.5)
    - {id: R117, x: 18.5, y: 11.1}
    - {id: R112, x: 18.5, y: 8.5}
    - {id: R113, x: 18.5, y: 6.0}
    - {id: R114, x: 18.5, y: 3.9}
    - {id: R115, x: 18.5, y: 1.4}
    # bottom aisle (y 1.4)
    - {id: R109, x: 16.0, y: 1.4}
    - {id: R108, x: 14.0, y: 1.4}
    - {id: R105, x: 12.0, y: 1.4}
    - {id: R104, x: 10.0, y: 1.4}
    - {id: R103, x: 8.0, y: 1.4}
    - {id: R102, x: 6.0, y: 1.4}
    - {id: R16, x: 4.0, y: 1.4}
    # the niche with the brown goal, and the parking bay
    - {id: R17, x: 8.0, y: 4.2}
    - {id: R15, x: 4.0, y: 4.2}
    # under the racks
    - {id: S1, x: 4.0, y: 11.1, kind: S}
    - {id: S2, x: 6.0, y: 11.1, kind: S}
    - {id: S3, x: 8.0, y: 11.1, kind: S}
    - {id: S4, x: 10.0, y: 11.1, kind: S}
    - {id: S5, x: 14.0, y: 11.1, kind: S}
    - {id: S6, x: 16.0, y: 11.1, kind: S}
    - {id: S7, x: 6.0, y: 3.9, kind: S}
    - {id: S8, x: 10.0, y: 3.9, kind: S}
    - {id: S9, x: 12.0, y: 3.9, kind: S}
    - {id: S10, x: 14.0, y: 3.9, kind: S}
    - {id: S11, x: 16.0, y: 3.9, kind: S}
    - {id: S12, x: 10.0, y: 7.5, kind: S}
  edges:
    - [P, R100]
    - [R100, R20]
    - [R20, R21]
    - [R21, R32]
    - [R32, R31]
    - [R31, R30]
    - [R30, R29]
    - [R29, R28]
    - [R28, R107]
    - [R107, R101]
    - [R101, R110]
    - [R110, R111]
    - [R107, R106]
    - [R111, R117]
    - [R117, R112]
    - [R112, R113]
    - [R113, R114]
    - [R114, R115]
    - [R115, R109]
    - [R109, R108]
    - [R108, R105]
    - [R105, R104]
    - [R104, R103]
    - [R103, R102]
    - [R102, R16]
    - [R16, P]
    - [R103, R17]
    - [R16, R15]
    - [R31, S1]
    - [R30, S2]
    - [R29, S3]
    - [R28, S4]
    - [R101, S5]
    - [R110, S6]
    - [R102, S7]
    - [R104, S8]
    - [R105, S9]
    - [R108, S10]
    - [R109, S11]
    - [S4, S12]
    - [S12, S8]
