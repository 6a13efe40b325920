# The thesis scenario (Shah 2010-style set-up, chapters 3-5): one params file for every node.
# SI units, ISO 8855 axes (x forward, y left, z up), corners FL, FR, RL, RR.
# Each section is validated by its node's schema (unknown keys are an error).

road_profile:
  ros__parameters: {}

vehicle_sim:
  ros__parameters:
    model: full_car            # quarter_car | half_car | full_car | full_car_seat
    body_mass: 1136.0
    body_roll_inertia: 460.0   # about x
    body_pitch_inertia: 2160.0 # about y
    corner_x: [1.15, 1.15, -1.65, -1.65]   # m, forward of the body CG
    corner_y: [0.5, -0.5, 0.5, -0.5]       # m, left of the body CG
    spring_stiffness: [36297.0, 36297.0, 19620.0, 19620.0]
    damping: [3924.0, 3924.0, 2943.0, 2943.0]
    unsprung_mass: [63.0, 63.0, 60.0, 60.0]
    tire_stiffness: [200000.0, 200000.0, 200000.0, 200000.0]
    tire_damping: [0.0, 0.0, 0.0, 0.0]
    seat_mass: 0.0             # > 0 with model full_car_seat
    seat_stiffness: 0.0
    seat_damping: 0.0
    seat_x: 0.0
    seat_y: 0.0

mount_force:
  ros__parameters: {}

fatigue:
  ros__parameters: {}

recorder:
  ros__parameters: {}
