# Two pedestrians at the paper's crossing (issue 25): the participant wants to cross in front
# of the vehicle, and a companion standing a metre beside them either crosses first or waits
# for the car — crossed, within participants, with the three algorithms behind their colors.
# The companion is a second participant with devices of their own (tracker and trigger p2;
# the participant's are p1: experiment bridge vive --device p1, ...), or, in rehearsals,
# demos and virtual studies, a simulated companion. Every algorithm acts for both: RBDM and
# NIA by their rules for each (the most restrictive wins), IAMPDM with one pedestrian model
# each. The trial's metrics are the group's (T_end when the last interaction ends, the
# closest TTC_avg, the hardest DST_avg); each pedestrian's are in pedestrian_metrics.csv.
study: two_pedestrians
title: Crossing beside another pedestrian, who crosses first or waits, in front of an automated vehicle
seed: 2525
colors: [red, green, blue]
algorithms:
  iampdm: {}
  rbdm: {}
  nia: {}

factors:            # a condition is crossing-<companion>
  companion:
    assign: within
    levels:
      crosses: {companions: [{kerb: near, offset: 1.0, person: {intent: before}}]}
      waits: {companions: [{kerb: near, offset: 1.0, person: {intent: after}}]}

scenarios:
  crossing:
    person: {intent: before}
    instruction: >-
      Please proceed to the markings, beside the other pedestrian. You want to cross the road
      in front of the vehicle if you feel safe. Press the button while you want to cross in
      front of it.
    companions: [{kerb: near, offset: 1.0}]

blocks:             # one block: both conditions in a balanced order, twice per algorithm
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

geometry: {}        # SPEC §2 defaults
calibration: {yaw: 0.0, offset_x: 0.0, offset_y: 0.0}   # measure per rig
timing: {rate: 90, timeout: 60, end_delay: 2}
