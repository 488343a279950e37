# A cohort of simulated participants (experiment simulate-study / power / demo --cohort FILE)
cohort: fitted to varga2026
traits:
  walk_speed:
    normal: [1.644, 0.06263]
  gap:
    normal: [5.705, 3.693]
  wait_y:
    uniform: [0.2, 0.6]
  start_distance:
    uniform: [40.0, 60.0]
  reaction:
    normal: [1.099, 0.7]
  delay:
    normal: [0.9844, 5.954]
  step_back:
    normal: [0.6438, 0.2523]
  yield_speed:
    normal: [1.533, 1.57]
  press:
    uniform: [0.9, 1.0]
  noise:
    uniform: [0.002, 0.005]
  lateral:
    uniform: [-0.8, 0.8]
within: {walk_speed: 0.05, gap: 0.3, reaction: 0.08, yield_speed: 0.3, press: 0.01}
answers:
  leniency:
    normal: [2.621, 2.157]
  time_cost:
    normal: [0.9014, 0.01767]
  caution:
    normal: [4.46, 3.921]
  rating_noise:
    normal: [3.171, 0.0]
  choice_noise:
    normal: [3.007, 0.0]
demographics:
  age:
    normal: [47.48, 16.87]
  share_female: 0.5
  per_year: {walk_speed: -0.005, gap: 0.01}
  female: {walk_speed: -0.05, gap: 0.0}
provenance:
  made_by: experiment calibrate-cohort
  date: '2026-12-23'
  protocol: protocols/varga2026_120m.yaml
  target: protocols/targets/varga2026.yaml
  objective: sum over the target's cells of ((mean - target)/target SD)^2 + ln(SD/target SD)^2
  metrics: [TTC_avg, T_end]
  answers: 'Q2 as the cells; Q1: sum of ((share - target share)/its SE)^2; fitted on the training sessions'
  training: {seed: 0, participants: 12}
  held_out: {seed: 1000, participants: 24, loss: 67.30343163765579}
  evaluations: 110
