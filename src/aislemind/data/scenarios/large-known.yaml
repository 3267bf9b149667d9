# The paper's larger VR warehouse experiment (Petkovic et al., Section 5, Fig. 9/10),
# all four goals known from the start. Four robots run planned paths read from
# JSON (large-robots.json). The worker starts at the bottom of the west corridor
# heading north -- towards yellow and brown at once -- and turns east along the
# first aisle past yellow. Robot r1 comes down the east corridor and along that
# aisle and cuts the way to brown; robot r2 patrols the second aisle, so the only
# detour is south: the worker turns right into the middle corridor (now also
# heading for cyan and purple), hesitates at the crossing with the bottom aisle,
# turns east towards cyan and brown and walks round to brown.
name: large-known
description: four known goals; a robot cuts the way to brown, the worker detours south and hesitates
warehouse: large
goals: large
robots:
  planned: large-robots.json
worker:
  start: L1
  heading: 90
  params: {speed: 1.2, hesitation: 0.0, hesitation_time: [1.5, 2.5]}
  script:
    - {go: brown, hesitate_at: [M0]}
rate: 10
noise: vr
seed: 3
