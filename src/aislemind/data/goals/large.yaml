# Goals of the larger VR warehouse (Petkovic et al., Section 5), named by colour.
# Order sets the drawing colours: purple, brown, cyan, yellow (aislemind.viz.GOAL_COLORS).
# Each stands 0.6 m off the aisle centre line, in front of a rack.
goals:
  - {id: purple, x: 9.75, y: 1.9}
  - {id: brown, x: 26.25, y: 6.9}
  - {id: cyan, x: 26.25, y: 1.9}
  - {id: yellow, x: 7.05, y: 5.7}
