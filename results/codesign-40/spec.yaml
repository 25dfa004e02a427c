# The resolved study spec (every default filled in), written by codesign run.
name: codesign
seed: 11
search_space:
  description: symmetric, perturbed and squashed layouts with 6 to 40 legs
  leg_counts:
    low: 6
    high: 40
    step: 2
  families:
  - type: thomson
    name: thomson
    seed: 0
  - type: perturbed
    name: perturbed
    base: thomson
    scale_rad:
      low: 0.01
      high: 1.0
      log: true
  - type: squashed
    name: squashed
    base: fibonacci
    factor:
    - 0.3
    - 1.0
    scale_rad: 0.0
  constraints:
    min_leg_angle_deg: 16.62572202409765
n_trials: 40
sampler:
  type: tpe
  options:
    n_startup_trials: 20
objectives:
- metric: success_rate
  task: null
  direction: maximize
- metric: n_legs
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
    eta_min: 0.8
    eta_exact_min: null
    min_leg_angle_deg: null
    duplicates: true
    quotas: null
tasks:
- flat
- leg_failure
training:
  budget_s: 20.0
  warm_start: true
  seed: null
evaluation:
  episodes: 16
  seed: null
  draw: shared
task_overrides: {}
executor:
  type: ray
  address: null
  workers: null
  cpus_per_trial: 1.0
storage: null
output: results/codesign-40
