# Final system performance of G and D as the rovers' communication radius shrinks (seed 000,
# Fig. 11). Run:  spacemarl study examples/studies/rover-comm-radius.yaml --size quick
# (add --backend pool --workers 2, or --backend ray [--address HOST:PORT]).
name: rover-comm-radius
description: >-
  CCEA teams trained with the global reward G and the difference reward D on the document's
  Fig. 4 layout, at communication radii from very small to the whole world.
env: rover-v0
presets: [paper-fig4]
grid:
  communication_radius: [2, 5, 10, 20, 80]
overrides:
  max_steps: 30
rewards: [global, difference]
algorithm: ccea
# CCEA's own champion curve uses the same fixed episodes as the final evaluation
config: {population_size: 40, eval_episodes: 8}
score: objective
seeds: 10
updates: 600
chunk: 50
eval_episodes: 8
seed: 0
sizes:
  smoke:
    {seeds: 2, updates: 4, chunk: 2, eval_episodes: 2,
     config: {population_size: 6, eval_episodes: 2}}
  quick:
    {seeds: 8, updates: 150, chunk: 25, eval_episodes: 4,
     config: {population_size: 20, eval_episodes: 4}}
  full:
    {seeds: 30, updates: 3000, chunk: 100, eval_episodes: 16,
     config: {population_size: 50, eval_episodes: 16}}
