# The paper's published results, as a target for `experiment calibrate-cohort`: what its 24
# participants (12 female, 12 male, age 47.5 ± 16.9) did. Objective: Tables 3 and 4, mean and SD
# per algorithm after IQR outlier removal, the trial the unit (T_end and TTC_avg in s, DST_avg in
# m/s²). Final questions: Q1's preferences (Table 5, participant 21 excluded) and Q2's scores
# (Table 6, mean and SD, 0-15).
target: varga2026
participants: 24
demographics: {age: [47.48, 16.87], female: 12, male: 12}  # §4.3: age mean and SD (years), sexes
objective:
  delayed_crossing:
    nia: {T_end: [28.49, 3.47], TTC_avg: [42.09, 36.75], DST_avg: [2.02, 1.33]}
    rbdm: {T_end: [18.87, 5.12], TTC_avg: [7.67, 0.56], DST_avg: [2.69, 1.16]}
    iampdm: {T_end: [27.51, 17.63], TTC_avg: [7.91, 1.43], DST_avg: [3.01, 0.92]}
  delayed_remaining:
    nia: {T_end: [29.71, 1.65], TTC_avg: [41.27, 35.72], DST_avg: [1.85, 1.38]}
    rbdm: {T_end: [16.12, 2.56], TTC_avg: [7.92, 0.17], DST_avg: [3.01, 0.57]}
    iampdm: {T_end: [17.18, 4.09], TTC_avg: [7.59, 0.10], DST_avg: [2.71, 0.37]}
final:
  q1: {nia: 5, rbdm: 14, iampdm: 5}
  q2: {nia: [7.04, 3.629], rbdm: [11.04, 3.665], iampdm: [10.00, 2.690]}
