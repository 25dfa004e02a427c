# The 18 symmetric (Thomson) variants from 6 to 40 legs, each evaluated once on the four tasks
# (isotropy for all of them comes with every trial). The grid sampler visits each leg count once.
name: symmetric
seed: 7
search_space: ../search_spaces/symmetric.yaml
n_trials: 18
sampler:
  type: grid
objectives:
  - {metric: relative_distance_error, direction: minimize}
tasks: [flat, leg_failure, payload, terrain]
training:
  budget_s: 120
evaluation:
  episodes: 64
executor:
  type: ray
