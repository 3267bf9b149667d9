# Goals of lab-block, the earlier reconstruction of the laboratory kept for the
# evaluation's training world 'lab' (see layouts/lab-block.yaml). Unchanged.
# Goals of the laboratory warehouse (Petkovic et al., Section 5), in front of racks.
# Order sets the drawing colours: purple, brown, cyan (aislemind.viz.GOAL_COLORS).
# The cyan goal is node R108 in the paper's text and R109 in its figure; R109 is
# the next node east of R108 in the reconstructed layout.
goals:
  - {id: R117, node: R117}
  - {id: R17, node: R17}
  - {id: R108, node: R108}
