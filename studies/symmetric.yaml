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
# The paper's sweeps (Fig. 4, 5, S3) score 5 s trajectories at 0.8 m/s for every task.
task_overrides:
  leg_failure: {duration_s: 5.0}
  payload: {duration_s: 5.0}
  terrain: {duration_s: 5.0}
training:
  sim_steps: 500000   # physics steps per body and task: the same compute for every body
  adapt: gains        # the protocol its committed results were made with (the default is now gains+rule)
evaluation:
  episodes: 64
  # Drawn before per-body episodes existed: every body of a leg count plays the same episodes.
  draw: shared
executor:
  type: ray
audit:
  size: 1                        # one body per leg count
  leg_counts: [6, 12, 20, 32, 40]
  tasks: [flat]
