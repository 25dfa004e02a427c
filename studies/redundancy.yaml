# The paper's redundancy study (Fig. 5, S3): 512 morphologies each for 12, 20 and 32 legs with
# isotropy spread evenly over [0.25, 0.93], four tasks. The quotas (8 bins x 64 per leg count)
# decide which candidates are simulated; the study stops when every bin is full (n_trials only
# caps the number of candidates looked at, pruned ones included).
name: redundancy
seed: 2026
search_space: ../search_spaces/redundancy.yaml
n_trials: 20000
sampler:
  type: random
objectives:
  - {metric: relative_distance_error, direction: minimize}   # mean over the tasks; a survey, not an optimisation
surrogate:
  prune:
    quotas: {metric: eta, by: n_legs, bins: 8, range: [0.25, 0.93], per_bin: 64}
tasks: [flat, leg_failure, payload, terrain]
# The paper's sweeps (Fig. 4, 5, S3) score 5 s trajectories at 0.8 m/s for every task.
task_overrides:
  leg_failure: {duration_s: 5.0}
  payload: {duration_s: 5.0}
  terrain: {duration_s: 5.0}
training:
  sim_steps: 500000   # physics steps per body and task: the same compute for every body
evaluation:
  episodes: 64
  draw: per_body  # each body plays failure scenarios of its own (the default)
executor:
  type: ray
