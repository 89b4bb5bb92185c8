# Parameters of the servo_backlash nodes, in ROS 2 params-file form:
#   ros2 run servo_backlash plant_node --ros-args --params-file config/servo.yaml
# '/**/' matches the nodes in any namespace (e.g. under -r __ns:=/servo).
# Names, types and defaults equal the declarations in servo_backlash/nodes/parameters.py
# (a test holds them equal).
/**/servo_plant:
  ros__parameters:
    velocity_constant: 4.0        # K [1/s], eq. (1), in [1e-6, 1e6]
    motor_time_constant: 1.0      # T_m [s], eq. (1), in [1e-6, 1e6]
    coulomb_friction: 2.5         # C [rad/s], eq. (4), in [0, 1e6]
    backlash_half_width: 1.0      # alpha [rad], eq. (3), in [0, 1e6]
    input_offset: 0.0             # theta_d [rad], constant drive K*theta_d, eq. (1)
    publish_rate: 500.0           # joint_states samples per second [Hz]
    initial_motor_angle: 0.0      # theta_m(0) [rad]
    initial_load_angle: 0.0       # theta_o(0) [rad], |theta_m - theta_o| <= alpha
    initial_input_angle: 0.0      # theta_i(0) [rad]
    input_limit: 1000.0           # largest |theta_i| accepted [rad]
    publish_clock: false          # the plant owns time and publishes /clock
    time_scale: 1.0               # simulated s per wall s with publish_clock
    joint_states_qos: reliable    # reliable | sensor_data
    encoder_resolution: 0.0       # q [rad per count] of joint_states, 0: exact (2π/4096: 12 bit)
    position_noise: 0.0           # sigma [rad] of white noise before quantisation, 0: none
    noise_seed: 0                 # seed of that noise (reproducible)
    publish_velocity: true        # false: joint_states positions only (velocity, effort empty)
    joints: []                    # joint names, one servo each; []: the single servo motor/load
    command_rate: 0.0             # joint_trajectory samples per second [Hz]; 0: publish_rate

/**/servo_analysis:
  ros__parameters:
    source: auto                  # auto | events | samples
    model_override: false         # true: use the five model parameters below, not the plant's
    velocity_constant: 4.0        # K [1/s] (only with model_override)
    motor_time_constant: 1.0      # T_m [s] (only with model_override)
    coulomb_friction: 2.5         # C [rad/s] (only with model_override)
    backlash_half_width: 1.0      # alpha [rad] (only with model_override)
    input_offset: 0.0             # theta_d [rad] (only with model_override)
    motor_joint: motor            # JointState name of theta_m
    load_joint: load              # JointState name of theta_o
    noise_level: 0.0              # sigma [rad] of the samples; 0: estimated from the data
    record: true                  # record to MCAP
    output_dir: recordings        # created if missing
    file_name: ''                 # '' -> servo_<date>_<time>.mcap; never overwritten
    flush_interval: 1.0           # [s] a SIGKILL loses at most this much
    max_file_size: 0              # [byte] rotate past this size; 0: never
    max_file_duration: 0.0        # [s] rotate after this long; 0: never
    record_topics: [input_angle, joint_states, events, plant_description, half_cycle, decrement, half_period, predictions, /diagnostics]
