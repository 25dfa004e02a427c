# The main job's smoke test: a dozen trials, some pruned by the surrogate, the rest trained and
# evaluated on flat ground (under 10 minutes on a 2-core machine).  codesign run studies/quick.yaml
name: quick
seed: 1
search_space: ../search_spaces/quick.yaml
n_trials: 12
sampler:
  type: random
objectives:
  - {metric: tracking_error_mps, task: flat, direction: minimize}
surrogate:
  prune:
    eta_min: 0.75          # perturbed layouts below this are not worth simulating here
tasks: [flat]
training:
  sim_steps: 200000   # a smoke test: less than the studies (500000), the same for every body
evaluation:
  episodes: 16
  draw: per_body  # each body plays failure scenarios of its own (the default)
executor:
  type: ray
  workers: 2
