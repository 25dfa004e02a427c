# The resolved study spec (every default filled in), written by codesign run.
name: symmetric
seed: 7
search_space:
  description: Thomson layouts, 6 to 40 legs in steps of 2
  leg_counts:
    low: 6
    high: 40
    step: 2
  families:
  - type: thomson
    name: thomson
    seed: 0
  constraints:
    min_leg_angle_deg: 16.62572202409765
n_trials: 18
sampler:
  type: grid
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
    quotas: null
tasks:
- flat
- leg_failure
- payload
- terrain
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
  episodes: 64
  seed: null
  draw: shared
task_overrides:
  leg_failure:
    duration_s: 5.0
  payload:
    duration_s: 5.0
  terrain:
    duration_s: 5.0
executor:
  type: ray
  address: null
  workers: null
  cpus_per_trial: 1.0
audit:
  size: 1
  seed: 0
  budget_factor: 10.0
  mpc_episodes: 4
  mpc_samples: 16
  mpc_horizon_s: 0.6
  tasks:
  - flat
  leg_counts:
  - 6
  - 12
  - 20
  - 32
  - 40
storage: null
output: null
