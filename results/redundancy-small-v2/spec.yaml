# The resolved study spec (every default filled in), written by codesign run.
name: redundancy-small-v2
seed: 2026
search_space:
  description: perturbed, squashed and banded layouts at 12, 20 and 32 legs for even
    isotropy coverage
  leg_counts:
  - 12
  - 20
  - 32
  families:
  - type: perturbed
    name: perturbed
    base: thomson
    scale_rad:
      low: 0.005
      high: 0.6
      log: true
  - type: squashed
    name: squashed
    base: fibonacci
    factor:
    - 0.2
    - 1.0
    scale_rad:
    - 0.0
    - 0.1
  - type: band
    name: band
    base: fibonacci
    height:
    - 0.28
    - 0.95
    scale_rad:
    - 0.0
    - 0.03
  constraints:
    min_leg_angle_deg: 16.6
n_trials: 3000
sampler:
  type: random
  options: {}
objectives:
- metric: relative_distance_error
  task: null
  direction: minimize
surrogate:
  metrics:
  - eta
  - eta_exact
  - a_min
  - a_max
  - a_min_exact
  - a_max_exact
  - eta_ellipsoid
  - thomson_energy
  - min_leg_angle_deg
  - disturbance_bound_n
  n_directions: 2048
  prune:
    eta_min: null
    eta_exact_min: null
    min_leg_angle_deg: null
    duplicates: true
    quotas:
      metric: eta
      by: n_legs
      bins: 8
      range:
      - 0.25
      - 0.93
      per_bin: 4
tasks:
- flat
- leg_failure
training:
  sim_steps: 500000
  max_wall_s: 600.0
  population: 8
  episodes: 4
  episode_s: 4.0
  train_commands: eval
  sigma0: 0.2
  adapt: gains
  observation: proprio
  fitness: null
  val_episodes: 12
  val_every: 3
  val_metric: null
  warm_start: true
  seed: null
evaluation:
  episodes: 32
  seed: null
  draw: shared
task_overrides:
  leg_failure:
    duration_s: 5.0
executor:
  type: ray
  address: null
  workers: 2
  cpus_per_trial: 1.0
audit:
  size: 4
  seed: 0
  budget_factor: 10.0
  mpc_episodes: 4
  mpc_samples: 16
  mpc_horizon_s: 0.6
  tasks:
  - flat
storage: null
output: null
