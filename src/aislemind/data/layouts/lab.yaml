# The laboratory warehouse of Petkovic et al., Section 5 (Swisslog's lab in Ettlingen,
# the HoloLens experiments).
#
# FROM THE PAPER (text of Section 5 and the caption of its layout figure): twelve racks;
# robots move over ground nodes R (where the worker walks) and S (under the racks); P is
# a picking station and R100 its queue node, both walkable like R; the worker starts at
# R32; goals in front of racks at R117 (purple), R17 (brown) and R108 (cyan; the
# figure's legend calls it R109); one robot parked at R15; the other moves forward from
# R107 and turns right towards R101, which blocks the worker's first path to R117, after
# which the only remaining path to R117 is also the best path to the other two goals;
# on it the worker reaches R103 and goes on to R104 without turning towards R17, heads
# for R109, turns round and walks past R17 back to P.
#
# RECONSTRUCTED (the figure's drawing is not in our copy, and no dimensions are
# published): every coordinate, the rack size, the aisle widths, the fences, the node
# names the paper does not mention (R16, R20, R21, R28-R31, R104-R106, R111-R115, S1-S12)
# and the edges. The twelve racks stand in three columns of four (2.8 m x 2.4 m each,
# two "upper" and two "lower", touching: robots drive under them); between the columns
# run two aisles, and around them the top aisle, the bottom aisle and the west and east
# lanes. Each inner aisle is closed half-way by a fence, so its halves are dead ends:
# that keeps the paper's "only remaining path" -- the worker cannot cut through the
# racks from the top aisle to the bottom one. The mobile robot's bay is R106, the dead
# end of the second aisle's upper half; R17 is in front of racks in the first aisle's
# lower half, off R103; R15 (the parked robot) in the second aisle's lower half.
#
#   y=15 +-------------------------------------------------------+
#        | R32  R31   R30    R29   R107    R101             R111 |  top aisle
#        |     [C1 ]  R28   [C2 ]  R106   [C3 ]             R117 |
#        |     [   ]  ===   [   ]  ===    [   ]             R112 |  === fence
#        |     [   ]  R17   [   ]  R15    [   ]             R114 |
#        | P    R16   R103   R104  R105    R108  R109       R115 |  bottom aisle
#   y=0  +-------------------------------------------------------+
#        x=0  (R100, R20, R21: west lane)                   x=20
#
# Shortest way R32 -> R117: the top aisle past R107 and R101, then down the east lane
# (about 20 m). With the mobile robot at R107/R101 the only other way is the long one
# (about 39 m): back along the top aisle, down the west lane past R100 to P, along the
# bottom aisle past R103 (R17's aisle) and R104 to R108/R109, up the east lane.
# Aisles and lanes are 2.6-3.0 m wide, so a robot (a 1 m disc) in one cuts it.
# Coordinates in metres.
name: lab
resolution: 0.05
outline: [[0, 0], [20, 0], [20, 15], [0, 15]]
racks:
  # column C1 (x 3.0 .. 5.8), top to bottom
  - {id: A1, x: 4.4, y: 11.2, width: 2.8, depth: 2.4}
  - {id: A2, x: 4.4, y: 8.8, width: 2.8, depth: 2.4}
  - {id: A3, x: 4.4, y: 6.4, width: 2.8, depth: 2.4}
  - {id: A4, x: 4.4, y: 4.0, width: 2.8, depth: 2.4}
  # column C2 (x 8.6 .. 11.4)
  - {id: B1, x: 10.0, y: 11.2, width: 2.8, depth: 2.4}
  - {id: B2, x: 10.0, y: 8.8, width: 2.8, depth: 2.4}
  - {id: B3, x: 10.0, y: 6.4, width: 2.8, depth: 2.4}
  - {id: B4, x: 10.0, y: 4.0, width: 2.8, depth: 2.4}
  # column C3 (x 14.2 .. 17.0)
  - {id: C1, x: 15.6, y: 11.2, width: 2.8, depth: 2.4}
  - {id: C2, x: 15.6, y: 8.8, width: 2.8, depth: 2.4}
  - {id: C3, x: 15.6, y: 6.4, width: 2.8, depth: 2.4}
  - {id: C4, x: 15.6, y: 4.0, width: 2.8, depth: 2.4}
walls:
  # the fences that close the two inner aisles half-way (y 7.6)
  - {points: [[5.8, 7.6], [8.6, 7.6]], thickness: 0.2}
  - {points: [[11.4, 7.6], [14.2, 7.6]], thickness: 0.2}
network:
  nodes:
    # west lane (x 1.5): the picking station P in the south-west corner, its queue R100
    - {id: P, x: 1.5, y: 1.4, kind: P}
    - {id: R100, x: 1.5, y: 4.0}
    - {id: R20, x: 1.5, y: 7.6}
    - {id: R21, x: 1.5, y: 10.6}
    - {id: R32, x: 1.5, y: 13.7}
    # top aisle (y 13.7)
    - {id: R31, x: 4.4, y: 13.7}
    - {id: R30, x: 7.2, y: 13.7}
    - {id: R29, x: 10.0, y: 13.7}
    - {id: R107, x: 12.8, y: 13.7}
    - {id: R101, x: 15.6, y: 13.7}
    - {id: R111, x: 18.5, y: 13.7}
    # upper halves of the inner aisles: R28, and the mobile robot's bay R106
    - {id: R28, x: 7.2, y: 10.0}
    - {id: R106, x: 12.8, y: 10.0}
    # east lane (x 18.5); R117 in front of rack C1
    - {id: R117, x: 18.5, y: 11.2}
    - {id: R112, x: 18.5, y: 8.8}
    - {id: R113, x: 18.5, y: 6.4}
    - {id: R114, x: 18.5, y: 4.0}
    - {id: R115, x: 18.5, y: 1.4}
    # bottom aisle (y 1.4); R108 and R109 in front of rack C4
    - {id: R16, x: 4.4, y: 1.4}
    - {id: R103, x: 7.2, y: 1.4}
    - {id: R104, x: 10.0, y: 1.4}
    - {id: R105, x: 12.8, y: 1.4}
    - {id: R108, x: 15.0, y: 1.4}
    - {id: R109, x: 16.6, y: 1.4}
    # lower halves of the inner aisles: R17 (the brown goal), R15 (the parked robot)
    - {id: R17, x: 7.2, y: 4.4}
    - {id: R15, x: 12.8, y: 4.4}
    # under the racks
    - {id: S1, x: 4.4, y: 11.2, kind: S}
    - {id: S2, x: 4.4, y: 8.8, kind: S}
    - {id: S3, x: 4.4, y: 6.4, kind: S}
    - {id: S4, x: 4.4, y: 4.0, kind: S}
    - {id: S5, x: 10.0, y: 11.2, kind: S}
    - {id: S6, x: 10.0, y: 8.8, kind: S}
    - {id: S7, x: 10.0, y: 6.4, kind: S}
    - {id: S8, x: 10.0, y: 4.0, kind: S}
    - {id: S9, x: 15.6, y: 11.2, kind: S}
    - {id: S10, x: 15.6, y: 8.8, kind: S}
    - {id: S11, x: 15.6, y: 6.4, kind: S}
    - {id: S12, x: 15.6, y: 4.0, kind: S}
  edges:
    # west lane
    - [P, R100]
    - [R100, R20]
    - [R20, R21]
    - [R21, R32]
    # top aisle
    - [R32, R31]
    - [R31, R30]
    - [R30, R29]
    - [R29, R107]
    - [R107, R101]
    - [R101, R111]
    # east lane
    - [R111, R117]
    - [R117, R112]
    - [R112, R113]
    - [R113, R114]
    - [R114, R115]
    # bottom aisle
    - [R115, R109]
    - [R109, R108]
    - [R108, R105]
    - [R105, R104]
    - [R104, R103]
    - [R103, R16]
    - [R16, P]
    # into the aisles' dead ends
    - [R30, R28]
    - [R107, R106]
    - [R103, R17]
    - [R105, R15]
    # under the racks: along each column, out at its top and bottom and into the aisles
    - [R31, S1]
    - [S1, S2]
    - [S2, S3]
    - [S3, S4]
    - [S4, R16]
    - [R29, S5]
    - [S5, S6]
    - [S6, S7]
    - [S7, S8]
    - [S8, R104]
    - [R101, S9]
    - [S9, S10]
    - [S10, S11]
    - [S11, S12]
    - [S12, R108]
    - [R28, S2]
    - [R28, S6]
    - [R106, S6]
    - [R106, S10]
    - [R17, S4]
    - [R17, S8]
    - [R15, S8]
    - [R15, S12]
    - [R117, S9]
    - [R21, S1]
