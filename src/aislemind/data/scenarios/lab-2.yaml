# The paper's second laboratory experiment (Petkovic et al., Section 5): the
# worker heads for R117 and changes its mind for R17 (turning back west) while the
# mobile robot drives west along the bottom aisle and up the west lane to R100,
# cutting the best way to R17 (west lane, bottom aisle). When the worker sees it, it
# turns round again for the long way to R17 (east along the top aisle, past R117)
# and finally returns to its first goal, R117.
# Reconstructed lab warehouse (data/layouts/lab.yaml); the robot's route is ours.
name: lab-2
description: changes of mind between R117 and R17 while a robot blocks the way to R17
warehouse: lab
goals: lab
robots:
  parked: [{id: parked, node: R15}]
  planned: lab-2-robots.json
worker:
  start: R32
  heading: 0
  params: {speed: 1.1, hesitation: 0.2}
  script:
    - {go: R117, until_time: 5}
    - {go: R17, until_time: 20}
    - {go: R117}
rate: 10
noise: hololens
seed: 2
