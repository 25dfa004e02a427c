# The redundancy study at a scale this 2-core machine runs in about an hour: 32 morphologies
# per leg count (8 isotropy bins x 4), flat ground and leg failure, every body trained with the
# same simulation budget (training.sim_steps), then audited (codesign audit).
name: redundancy-small-v2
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
  sim_steps: 500000   # physics steps per body and task: the same compute for every body
  adapt: gains        # the protocol its committed results were made with (the default is now gains+rule)
evaluation:
  episodes: 32
  # Drawn before per-body episodes existed: every body of a leg count plays the same episodes.
  draw: shared
executor:
  type: ray
  workers: 2
audit:
  size: 4          # bodies per leg count, one per eta bin
  tasks: [flat]
