# A2C on one Earth-observation satellite (reward R1) at the seed's three target coverages
# (seed 001, single-agent tuning). Run:
#   spacemarl study examples/studies/eos-coverage-a2c.yaml --size quick
name: eos-coverage-a2c
description: >-
  A2C (independent learner, one satellite) on the single-satellite preset at the seed's three
  target-coverage settings; the score is the images captured per evaluation episode.
env: eos-v0
preset: single
grid:
  coverage: ["75", "12.5-25", "25-50"]
algorithm: a2c
config:
  num_envs: 32
  learning_rate: 0.001
  trunk_sizes: [64, 64]
  trunk_activations: [relu, tanh]
score: captured_total
seeds: 4
updates: 4000
chunk: 500
log_every: 100
eval_episodes: 8
seed: 0
sizes:
  smoke:
    seeds: 2
    updates: 4
    chunk: 2
    log_every: 2
    eval_episodes: 2
    config: {num_envs: 4, trunk_sizes: [8], trunk_activations: [tanh]}
  quick: {seeds: 3, updates: 1000, chunk: 250, log_every: 50, eval_episodes: 4}
