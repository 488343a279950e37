# The paper's paradigm with the vehicle's speed and start distance as factors: 30 and
# 50 km/h, from 80 m and from 50 m, each a scenario (the algorithms stay behind colors).
# The algorithms hold each scenario's speed (no v_ref_veh in their parameters).
study: speed_distance
title: Crossing in front of an automated vehicle at two speeds and two distances
seed: 4242
colors: [red, green, blue]
algorithms:
  iampdm: {}
  rbdm: {}
  nia: {}

scenarios:
  slow_far:
    vehicle: {distance: 80, speed: 8.33}   # 30 km/h
    person: {intent: before}
    instruction: &cross >-
      Please proceed to the markings. You want to cross the road in front of the vehicle if
      you feel safe. Press the button while you want to cross in front of it.
  slow_near:
    vehicle: {distance: 50, speed: 8.33}
    person: {intent: before, approach: [40, 48]}   # the car starts closer: they walk up sooner
    instruction: *cross
  fast_far:
    vehicle: {distance: 80, speed: 13.89}  # 50 km/h
    person: {intent: before, gap: [3.0, 5.0]}      # a faster car asks for a longer gap
    instruction: *cross
  fast_near:
    vehicle: {distance: 50, speed: 13.89}
    person: {intent: before, approach: [40, 48], gap: [3.0, 5.0]}
    instruction: *cross

blocks:             # one block: the four conditions, counterbalanced, twice per algorithm
  - scenarios: [slow_far, slow_near, fast_far, fast_near]
    repetitions: 2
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

geometry: {}        # SPEC §2 defaults; each scenario sets the vehicle's start
calibration: {yaw: 0.0, offset_x: 0.0, offset_y: 0.0}   # measure per rig
timing: {rate: 90, timeout: 60, end_delay: 2}
