# A small robotized warehouse: a 30 m x 20 m hall with two rows of three rack
# blocks (each 6 m x 4 m, racks 1 m deep back to back), 3 m aisles, a picking
# station wall in the south-west corner. Coordinates in metres.
name: example
resolution: 0.05
outline: [[0, 0], [30, 0], [30, 20], [0, 20]]
racks:
  # row 1 (y 3..7)
  - {id: A1, x: 6.0, y: 5.0, width: 6.0, depth: 4.0}
  - {id: A2, x: 15.0, y: 5.0, width: 6.0, depth: 4.0}
  - {id: A3, x: 24.0, y: 5.0, width: 6.0, depth: 4.0}
  # row 2 (y 11..15)
  - {id: B1, x: 6.0, y: 13.0, width: 6.0, depth: 4.0}
  - {id: B2, x: 15.0, y: 13.0, width: 6.0, depth: 4.0}
  - {id: B3, x: 24.0, y: 13.0, width: 6.0, depth: 4.0}
walls:
  - {points: [[0, 17.5], [4, 17.5]], thickness: 0.3}
network:
  nodes:
    - {id: P1, x: 1.5, y: 18.75, kind: P}
    - {id: R1, x: 1.5, y: 9.0}
    - {id: R2, x: 10.5, y: 9.0}
    - {id: R3, x: 19.5, y: 9.0}
    - {id: R4, x: 28.5, y: 9.0}
    - {id: S1, x: 6.0, y: 5.0, kind: S}
  edges: [[P1, R1], [R1, R2], [R2, R3], [R3, R4], [R2, S1]]
