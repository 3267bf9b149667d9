# The paper's 24-robot experiment (Petkovic et al., Section 5) in the larger VR
# warehouse: three groups of eight robots start equally spaced on the far-left,
# middle and far-right vertical corridors; each repeatedly drives to a random
# adjacent node of the robot network (never straight back, unless it must; if
# another robot picked the same node in that step, it waits). A worker visits
# yellow, cyan and purple among them, detouring or waiting where robots cut the way.
name: large-24
description: 24 robots on the paper's random walk; a worker visits yellow, cyan, purple
warehouse: large
goals: large
robots:
  random_walk: {count: 24, speed: 1.0}
worker:
  start: [10.0, 11.3]
  params: {speed: 1.2, hesitation: 0.2}
  script:
    - {go: yellow}
    - {wait: 2}
    - {go: cyan}
    - {wait: 2}
    - {go: purple}
rate: 10
noise: vr
seed: 24
duration: 120
