# The paper's second laboratory experiment (Petkovic et al., Section 5): the
# worker heads for R117, changes its mind for R17 just as the mobile robot
# drives along the bottom aisle to R102 and cuts the best way to R17 (west lane,
# bottom aisle), turns round again for the long way to R17 and finally returns
# to its first goal, R117. Reconstructed lab warehouse; the robot's route is ours.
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
    - {go: R17, until_time: 15}
    - {go: R117}
rate: 10
noise: hololens
seed: 2
