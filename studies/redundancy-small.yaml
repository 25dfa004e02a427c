# The redundancy study at a scale this 2-core machine runs in about an hour: 32 morphologies
# per leg count (8 isotropy bins x 4), flat ground and leg failure.
name: redundancy-small-v1
seed: 2026
search_space: ../search_spaces/redundancy.yaml
n_trials: 3000
sampler:
  type: random
objectives:
  - {metric: relative_distance_error, direction: minimize}
surrogate:
  prune:
    quotas: {metric: eta, by: n_legs, bins: 8, range: [0.25, 0.93], per_bin: 4}
tasks: [flat, leg_failure]
# The paper's sweeps (Fig. 4, 5, S3) score 5 s trajectories at 0.8 m/s for every task.
task_overrides:
  leg_failure: {duration_s: 5.0}
training:
  budget_s: 20
evaluation:
  episodes: 32
executor:
  type: ray
  workers: 2
