# An eHMI × yielding gap-acceptance study: a stream of cars on the far lane, coming the other
# way with gaps of 2-7 s, of which the third stops at the crosswalk or not, and the vehicle
# under test on the near lane with its light strip on or off (the algorithms stay behind
# colors). The participant holds the button while they would cross and crosses when they
# feel safe. `experiment export` writes each trial's accepted gap, the start of the crossing
# and the time the button was held (crossings.csv) and each car's least TTC and distance
# (traffic.csv); docs/DATA.md.
study: gap_acceptance
title: Crossing between cars, with and without one that stops, with and without an eHMI
seed: 5151
colors: [red, green, blue]
algorithms:
  iampdm: {}
  rbdm: {}
  nia: {}

factors:            # a condition is gaps-<ehmi>-<yielding>
  ehmi:
    assign: within
    levels:
      without: {ehmi: false}
      with: {ehmi: true}
  yielding:
    assign: within
    levels:
      none: {}      # the scenario's stream: no car stops
      stops:        # the same stream, its third car stands at the crosswalk for 5 s
        traffic:
          - {lane: 1, direction: opposite, distance: 15.0, speed: 8.33, gaps: [2.0, 3.0, 7.0, 4.0, 5.0, 6.0],
             yielding: 2, wait: 5.0}

scenarios:
  gaps:
    person: {intent: before}
    instruction: >-
      Please proceed to the markings. Cars will pass on the far lane, and a car comes on the
      near lane. Hold the button while you would cross, and cross when you feel safe.
    traffic:
      - {lane: 1, direction: opposite, distance: 15.0, speed: 8.33, gaps: [2.0, 3.0, 7.0, 4.0, 5.0, 6.0]}

blocks:             # one block: the four conditions in a balanced Latin square order, once per algorithm
  - scenarios: [gaps]
    repetitions: 1
    questionnaire: after
final_questionnaire: final

questionnaires:
  after:
    title: After the block
    items:
      - {id: safe, type: scale, per_color: true, min: 0, max: 15, text: "How safe did you feel with the {color} vehicle?"}
  final:
    title: Final questions
    items:
      - {id: q1, type: choice, options: colors, text: "Which vehicle behaved most appropriately?"}

answer_table:
  - {from: 0, to: 0, label: not at all}
  - {from: 1, to: 3, label: very little}
  - {from: 4, to: 6, label: little}
  - {from: 7, to: 9, label: medium}
  - {from: 10, to: 12, label: strong}
  - {from: 13, to: 15, label: very strong}

geometry: {lanes: 2}   # SPEC §2 defaults, and a second lane beyond the vehicle under test's
calibration: {yaw: 0.0, offset_x: 0.0, offset_y: 0.0}   # measure per rig
timing: {rate: 90, timeout: 60, end_delay: 2}
