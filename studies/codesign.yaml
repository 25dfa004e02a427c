# Co-design: find robots that perform well with few legs. Multi-objective TPE over leg count and
# layout; the surrogate prunes poorly isotropic candidates, touching feet and repeats before any
# simulation (`codesign status results/codesign` prints how much simulation that saved).
name: codesign
seed: 11
search_space: ../search_spaces/codesign.yaml
n_trials: 300
sampler:
  type: tpe
  options: {n_startup_trials: 20}
objectives:
  - {metric: success_rate, direction: maximize}   # mean over the tasks
  - {metric: n_legs, direction: minimize}
surrogate:
  prune:
    eta_min: 0.8
tasks: [flat, leg_failure]
training:
  sim_steps: 500000   # physics steps per body and task: the same compute for every body
evaluation:
  episodes: 32
  # Drawn before per-body episodes existed: every body of a leg count plays the same episodes.
  draw: shared
executor:
  type: ray
