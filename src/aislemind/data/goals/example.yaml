# Goals in front of racks of the example warehouse (metres).
goals:
  - {id: north, x: 15.0, y: 16.5}
  - {id: east, x: 28.5, y: 13.0}
  - {id: south, x: 24.0, y: 1.5}
  - {id: station, node: P1}
