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
seeds: 10
generations: 600
population: 40
chunk: 50
eval_episodes: 8
seed: 0
sizes:
  smoke: {seeds: 2, generations: 4, population: 6, chunk: 2, eval_episodes: 2}
  quick: {seeds: 8, generations: 150, population: 20, chunk: 25, eval_episodes: 4}
  full: {seeds: 30, generations: 3000, population: 50, chunk: 100, eval_episodes: 16}
