# The rig's wall screen for the participant's view (experiment view participant --screen FILE):
# three corners of the projected image as the participant sees it, in the tracker's room
# frame [m] (x, y on the floor, z up; the protocol's calibration maps the room into the
# scene). This is the paper's rig as SPEC §1–2 read it: the participant walks across the room
# (y, from the start mark at 4.25 m over the lane to the far side) and looks along the street
# at the approaching vehicle through an 8 m × 4.5 m wall 2 m ahead — about 120° of view
# from the middle of the room, the start mark 0.5 m from the wall's left edge.
screen:
  lower_left: [2.0, 4.75, 0.0]
  lower_right: [2.0, -3.25, 0.0]
  upper_left: [2.0, 4.75, 4.5]
  pixels: [1920, 1080]        # the projector's image
eye_offset: [0.0, 0.0, 0.65]  # [m] from the tracked point (a waist tracker) to the eyes
