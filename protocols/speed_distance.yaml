# The paper's paradigm with the vehicle's speed and start distance as factors: 30 and
# 50 km/h, from 80 m and from 50 m, crossed within participants (the algorithms stay behind
# colors). The algorithms hold each condition's speed (no v_ref_veh in their parameters).
study: speed_distance
title: Crossing in front of an automated vehicle at two speeds and two distances
seed: 4242
colors: [red, green, blue]
algorithms:
  iampdm: {}
  rbdm: {}
  nia: {}

factors:            # each level changes every scenario; a condition is crossing-<speed>-<distance>
  speed:
    assign: within
    levels:
      slow: {vehicle: {speed: 8.33}}                            # 30 km/h
      fast: {vehicle: {speed: 13.89}, person: {gap: [3.0, 5.0]}}  # 50 km/h: a longer gap asked
  distance:
    assign: within
    levels:
      far: {vehicle: {distance: 80}}
      near: {vehicle: {distance: 50}, person: {approach: [40, 48]}}  # they walk up sooner

scenarios:
  crossing:
    person: {intent: before}
    instruction: >-
      Please proceed to the markings. You want to cross the road in front of the vehicle if
      you feel safe. Press the button while you want to cross in front of it.

blocks:             # one block: the four conditions in a balanced Latin square order, twice per algorithm
  - scenarios: [crossing]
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

geometry: {}        # SPEC §2 defaults; the factors set the vehicle's start
calibration: {yaw: 0.0, offset_x: 0.0, offset_y: 0.0}   # measure per rig
timing: {rate: 90, timeout: 60, end_delay: 2}
