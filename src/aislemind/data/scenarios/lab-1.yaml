# The paper's first laboratory experiment (Petkovic et al., Section 5, Fig. 6/7),
# on the reconstructed lab warehouse (data/layouts/lab.yaml). The worker starts at
# R32 and heads for R117 along the top aisle; the mobile robot drives out of its bay
# (R106, the dead end of the second inner aisle), reaches the top aisle at R107 and
# turns right towards R101, cutting that path. The worker turns back and takes the
# only other way -- west lane past R100 and P, bottom aisle -- which is also the best
# way to R17 and R108. At R103 it does not turn into R17's aisle, goes on past R104
# towards R108/R109, dithers there (wandering) before reaching R109, then turns round
# and walks past R17's aisle back to the picking station P: no known goal.
name: lab-1
description: robot blocks the way to R117, worker turns back, wanders near R108/R109, walks past R17 to P
warehouse: lab
goals: lab
robots:
  parked: [{id: parked, node: R15}]
  planned: lab-1-robots.json
worker:
  start: R32
  heading: 0
  params: {speed: 1.1, hesitation: 0.2}
  script:
    - {go: R117, until_node: R105}
    - {wander: 4}
    - {go: P}
rate: 10
noise: hololens
seed: 1
