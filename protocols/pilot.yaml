# A short study for demos, dry runs and tests: one block, one trial per algorithm and scenario.
study: pilot
title: Pilot (6 trials)
seed: 7
colors: [red, green, blue]
algorithms:
  iampdm: {}
  rbdm: {}
  nia: {}
scenarios:
  crossing:
    person: {intent: before}
    instruction: You want to cross in front of the vehicle. Press the button while you want to cross.
  delayed_remaining:
    person: {intent: before, change_to: after, approach: [60, 78]}
    instruction: You want to cross in front of the vehicle, then change your mind and let it pass first.
blocks:
  - scenarios: [crossing, delayed_remaining]
    repetitions: 1
    questionnaire: quick
final_questionnaire: final
questionnaires:
  quick:
    title: After the block
    items:
      - {id: safe, type: scale, per_color: true, min: 0, max: 15, text: "How safe did you feel with the {color} vehicle?"}
  final:
    title: Final questions
    items:
      - {id: q1, type: choice, options: colors, text: "Which vehicle behaved most appropriately?"}
      - {id: q2, type: scale, per_color: true, min: 0, max: 15,
         text: "Can you imagine a {color} vehicle with this decision-making operating in real traffic?"}
answer_table:
  - {from: 0, to: 0, label: not at all}
  - {from: 1, to: 3, label: very little}
  - {from: 4, to: 6, label: little}
  - {from: 7, to: 9, label: medium}
  - {from: 10, to: 12, label: strong}
  - {from: 13, to: 15, label: very strong}
