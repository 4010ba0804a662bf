# mdc_ros runtime parameters: a standard ROS 2 parameter file.
#   ros2 run mdc_ros physics_node --ros-args -r __ns:=/mdc --params-file config/mdc.yaml
#   mdc-launch --params-file config/mdc.yaml
# Units: lengths and positions in the chain unit, mm for the paper's arm (every ROS topic uses
# it too; only the PyBullet world is in metres, via length_scale); angles rad; times s;
# rates Hz. Every value here is the built-in default (mdc_ros/nodes/params.py); doubles must be
# written with a decimal point (100.0, not 100).

/**:
  ros__parameters:
    n_modules: 3                     # number of modules n (one module node each), 1..128
                                     # (the PyBullet physics stand-in moves at most 121)
    dof_per_module: 1                # joints per module: 1 (the planar arm) | 2 (a yaw and a
                                     # pitch: the spatial arm, law p;
                                     # docs/spatial.md)
    lengths: [100.0, 100.0, 100.0]   # link lengths, mm, n entries, each > 0
    gain: 1.0                        # the paper's gain r, 1/s: command = gain * view error
    dt: 0.01                         # control period, s (100 Hz; the lockstep step of eq. 1)
    mode: lockstep                   # lockstep (eq. 1 exactly) | realtime (free running)
    command_timeout: 0.25            # watchdog: brake a joint whose command is older, s
    goal_tolerance: 0.001            # goal reached within this distance, mm
    topology: neighbour              # neighbour: a module reads its own joint and its
                                     # neighbours' relays | global: every module reads
                                     # /joint_states (docs/topology.md)
    join_timeout: 10.0               # lockstep: a joining module's first answer, s (a module
                                     # waits half of it for a neighbour never heard)
    law: p                           # the modules' law (docs/laws.md): p (the paper's) | pi |
                                     # pid | boost (topology global); the monitor analyses it
    ki: 3.0                          # pi, pid: integral gain, 1/s (relative to gain)
    windup: 0.0001                   # pi, pid: |ki * integral| kept within this, rad/s
    kd: 0.002                        # pid: derivative gain, s
    tau: 0.1                         # pid: time constant of the derivative's filter, s
    boost_floor: 0.5                 # boost: smallest eigenvalue of S the loop is let to see
    boost_near: 0.1                  # boost: full lift within this share of the reach of the
                                     # goal, none beyond twice it
    delay_margin: 0.5                # realtime: a module's gain stays within this share of
                                     # the stable limit at the age of its view (0: off)
    relay_hold: 0.0                  # fault injection: hold each relay value this long, s

/mdc/physics:
  ros__parameters:
    initial: [-0.017453292519943295, 0.0, 0.0]   # initial angles, rad: the paper's (-1, 0, 0) deg
                                     # (spatial: 2n, yaw_1, pitch_1, yaw_2, ...)
    goal: [0.0, 100.0]               # initial goal (x, y) in base_link, mm (spatial: or x, y, z)
    state_rate: 100.0                # realtime: engine step and /joint_states rate, Hz
    min_state_rate: 10.0             # realtime backpressure: the state rate follows what the
                                     # modules answer, down to this, Hz (docs/topology.md)
    substeps: 1                      # engine steps per physics step (docs/benchmarks.md)
    max_joint_speed: 10.0            # commands clamped to +- this, rad/s
    max_joint_force: 10.0            # motor and brake torque limit, N m
    link_mass: 0.1                   # mass of each link, kg
    length_scale: 0.001              # metres per mm in the PyBullet world, m
    gravity: 9.81                    # along -z, the joint axes (horizontal arm), m/s^2; the
                                     # spatial arm runs with gravity off
    gui: false                       # true opens the PyBullet GUI
    startup_timeout: 30.0            # lockstep: wait this long for every module, s
    marker_rate: 10.0                # /mdc/markers rate, Hz of (sim) time
    wait_for: ''                     # lockstep: extra /joint_states readers to wait for
    joint_state_topics: true         # neighbour: module_<i>/joint_state per joint (mdc-launch
                                     # --isolation threads: false, the container hands them out)

# /mdc/module_<i>: index (1..n) is set per module by the launcher (-p index:=<i>); a section
# such as /mdc/module_2: ros__parameters: {gain: 0.5} would give that module its own values.

/mdc/monitor:
  ros__parameters:
    classify_tol: 0.001              # marginal when |re| <= tol * gain, oscillatory |im| > it
    motion_tol: 0.001                # a mode moves the effector when |J v| / ||J|| > this
    analysis_rate: 20.0              # realtime: analyses per s at most (0: every state)
