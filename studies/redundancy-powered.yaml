# The redundancy study sized for power (issue: "a powered study"). `codesign power
# results/redundancy-small-v2 --write-quotas --eta-range 0.505 0.845` asks for 109 bodies per leg
# count and isotropy bin so that 21 of the 24 mid-range comparisons (flat and leg failure; 12 vs 20,
# 12 vs 32, 20 vs 32 legs; eta bins [0.505, 0.59, 0.675, 0.76, 0.845], the pilot's bins 3-6) have
# 80% power at alpha 0.05 with Bonferroni over the three pairs; the other three (20 vs 32 legs on
# flat ground) have pilot effects near zero and would need more than 400. The quotas cover those
# four bins only: the low-eta bins need no power and no 12-leg layout reaches much above 0.85.
# 3 x 4 x 109 = 1,308 bodies x 2 tasks: about 10 hours on a 2-core machine, so it runs in parts
# (`codesign run studies/redundancy-powered.yaml` again continues it; commit the results folder
# with its journal between parts). A new seed: the bodies are not the pilot's.
name: redundancy-powered
seed: 2027
search_space: ../search_spaces/redundancy.yaml
n_trials: 60000
sampler:
  type: random
objectives:
  - {metric: relative_distance_error, direction: minimize}
surrogate:
  prune:
    quotas: {metric: eta, by: n_legs, bins: 4, range: [0.505, 0.845], per_bin: 109}
tasks: [flat, leg_failure]
# The Thomson layouts of 12, 20 and 32 legs, trained and evaluated like every body, outside the quotas.
references: [thomson]
task_overrides:
  leg_failure: {duration_s: 5.0}
training:
  sim_steps: 500000   # physics steps per body and task: the same compute for every body
evaluation:
  episodes: 32
  # Drawn before per-body episodes existed: every body of a leg count plays the same episodes.
  draw: shared
executor:
  type: ray
  workers: 2
audit:
  size: 3          # bodies per leg count, one per eta bin
  tasks: [flat]
