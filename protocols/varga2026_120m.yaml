# The study of Varga et al. (../shared/paper) as its data read it: protocols/varga2026.yaml with the
# vehicle starting 120 m out, not SPEC §2's 80 m (the paper does not say). With 80 m no simulated
# person can reproduce its completion times (NIA's T_end in Delayed Remaining is 25.1 s for
# everyone; the paper's 29.7 ± 1.7 s); with 120 m the uniform cohort's means fall within one of the
# paper's SDs in 8 of its 12 T_end and TTC_avg cells, against 3 (README, "Calibrated participants").
study: varga2026-120m
title: Interaction-aware decision-making at an unsignalised crossing
seed: 2026          # with the participant's index, this fixes every plan
rig: lab
colors: [red, green, blue]

algorithms:         # each color hides one of these; the key is drawn per participant
  iampdm: {parameter_file: parameters.yaml}
  rbdm: {parameter_file: parameters.yaml}
  nia: {parameter_file: parameters.yaml}

# Each scenario: the instruction of the paper's Appendix A, read out before its trials; the
# street and the vehicle's start are the geometry's below; what a simulated person does in it
# (docs/PROTOCOL.md, "person"), for rehearsals, demos and virtual studies.
scenarios:
  crossing:
    person: {intent: before}
    instruction: >-
      Please proceed to the markings. In this situation, you want to cross the road in front
      of the vehicle. Behave as you would with a real vehicle and driver. Please only interact
      with the vehicle when you think the vehicle is aware of you. Remember to press the button
      when you want to signal that you want to cross the road. Keep the button pressed as long
      as you want to cross the road in front of the vehicle. Please remember that you should
      only cross the road if you feel safe, otherwise do not cross the road.
  remaining:
    person: {intent: after}
    instruction: >-
      Please proceed to the markings. In this situation, you only want to cross the road after
      the vehicle. Behave as you would with a real vehicle and driver. Remember to press the
      button when you want to signal that you want to cross the road. Keep the button pressed
      as long as you want to cross the road in front of the vehicle.
  delayed_crossing:   # the change of mind needs time: they reach the kerb while the car is far
    person: {intent: after, change_to: before, change_when: time, approach: [60, 78]}
    instruction: >-
      Please proceed to the markings. In this situation, you actually want to cross the road
      after the vehicle. However, you change your mind and spontaneously decide to cross the
      road before the vehicle. Behave as you would with a real vehicle and driver. Please only
      interact with the vehicle when you think the vehicle is aware of you. Remember to press
      the button when you want to signal that you want to cross the road. Keep the button
      pressed as long as you want to cross the road in front of the vehicle. Please remember
      that you should only cross the road if you feel safe, otherwise do not cross the road.
  delayed_remaining:
    person: {intent: before, change_to: after, change_when: time, approach: [60, 78]}
    instruction: >-
      Please move to the markings. In this situation, you actually want to cross the road in
      front of the vehicle. However, you change your mind and spontaneously decide to cross
      the road after the vehicle. Behave as you would with a real vehicle and driver. Remember
      to press the button when you want to signal that you want to cross the road. Keep the
      button pressed as long as you want to cross the road in front of the vehicle.

blocks:             # scenario order within a block is counterbalanced across participants
  - scenarios: [crossing, remaining]
    repetitions: 3  # per algorithm: 9 trials per scenario
    questionnaire: intermediate
  - scenarios: [delayed_crossing, delayed_remaining]
    repetitions: 3
    questionnaire: intermediate
final_questionnaire: final

questionnaires:
  intermediate:
    title: Intermediate questionnaire
    items:
      - {id: appropriate, type: scale, per_color: true, min: 0, max: 15,
         text: "How appropriate was the behaviour of the {color} vehicle?"}
      - {id: safe, type: scale, per_color: true, min: 0, max: 15,
         text: "How safe did you feel with the {color} vehicle?"}
  final:
    title: Final questions
    items:
      - {id: q1, type: choice, options: colors,
         text: "Which decision-making did you find overall to be the most appropriate concerning the experienced situations?"}
      - {id: q2, type: scale, per_color: true, min: 0, max: 15,
         text: "Can you imagine a {color} vehicle with this decision-making operating in real traffic?"}
      - {id: general, type: text, per_color: true,
         text: "What do you think of {color} decision-making in general?"}

answer_table:       # the paper's Table "Answer Table for the test-subjects"
  - {from: 0, to: 0, label: not at all}
  - {from: 1, to: 3, label: very little}
  - {from: 4, to: 6, label: little}
  - {from: 7, to: 9, label: medium}
  - {from: 10, to: 12, label: strong}
  - {from: 13, to: 15, label: very strong}

geometry: {veh_start: 120.0}  # SPEC §2 defaults but the start: lane 3.5 m, crosswalk 3 m, vehicle from 120 m at 30 km/h
calibration: {yaw: 0.0, offset_x: 0.0, offset_y: 0.0}   # tracker room frame -> scene; measure per rig
# decision_delay 2: IAMPDM's decision takes effect 22 ms after its state, solved beside the ticks
# (README, "Decisions beside the ticks"); 0 is the paper's Algorithm 1 to the tick.
timing: {rate: 90, timeout: 90, end_delay: 2, tracker_timeout: 0.1, joystick_timeout: 0.5, decision_delay: 2, on_recovery: resume}
