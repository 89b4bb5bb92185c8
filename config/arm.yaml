# A three-joint arm: one exact servo per joint, each with its own gear play and friction.
#   servo-backlash plant --ros-args -r __ns:=/arm --params-file config/arm.yaml
# The top-level values are every joint's default; the map under a joint's name overrides
# them for that joint (the plant's <joint>.<parameter>, e.g. shoulder.velocity_constant).
/**/servo_plant:
  ros__parameters:
    joints: [shoulder, elbow, wrist]
    publish_rate: 500.0           # one joint_states message a tick for all joints [Hz]
    command_rate: 0.0             # joint_trajectory samples per second; 0: publish_rate
    motor_time_constant: 1.0      # T_m [s], every joint's default
    shoulder:                     # K = 10, C = 0: rings into the backlash limit cycle
      velocity_constant: 10.0
      coulomb_friction: 0.0
      backlash_half_width: 0.1
    elbow: {velocity_constant: 4.0, coulomb_friction: 2.5, backlash_half_width: 1.0}
    wrist: {velocity_constant: 8.0, motor_time_constant: 0.5, coulomb_friction: 0.5, backlash_half_width: 0.05}
