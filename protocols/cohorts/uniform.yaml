# A cohort of simulated participants (experiment simulate-study / power / demo --cohort FILE)
cohort: uniform
traits:
  walk_speed:
    uniform: [1.1, 1.6]
  gap:
    uniform: [2.5, 4.5]
  wait_y:
    uniform: [0.2, 0.6]
  start_distance:
    uniform: [40.0, 60.0]
  reaction:
    uniform: [0.3, 0.8]
  delay:
    uniform: [1.5, 4.0]
  step_back:
    uniform: [0.4, 0.8]
  yield_speed:
    uniform: [2.0, 5.0]
  press:
    uniform: [0.9, 1.0]
  noise:
    uniform: [0.002, 0.005]
  lateral:
    uniform: [-0.8, 0.8]
within: {walk_speed: 0.05, gap: 0.3, reaction: 0.08, yield_speed: 0.3, press: 0.01}
answers:
  leniency:
    normal: [0.0, 0.0]
  time_cost:
    normal: [0.6, 0.0]
  caution:
    normal: [0.0, 0.0]
  rating_noise:
    normal: [1.5, 0.0]
  choice_noise:
    normal: [0.5, 0.0]
provenance: {source: the ranges every simulated person was drawn from before cohorts were data (core.cohort.UNIFORM);
    not fitted to any study}
