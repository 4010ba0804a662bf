# mdc_ros runtime parameters: a standard ROS 2 parameter file.
#   ros2 run mdc_ros physics_node --ros-args -r __ns:=/mdc --params-file config/mdc.yaml
#   mdc-launch --params-file config/mdc.yaml
# Units: lengths and positions in the chain unit, mm for the paper's arm (every ROS topic uses
# it too; only the PyBullet world is in metres, via length_scale); angles rad; times s;
# rates Hz. Every value here is the built-in default, and this file is generated from the
# parameter table: python -m mdc_ros.interface.params > config/mdc.yaml. Doubles must be
# written with a decimal point (100.0, not 100).

/**:
  ros__parameters:
    n_modules: 3                     # number of modules n, one module node each
    dof_per_module: 1                # joints per module: 1 (the planar arm, joint_<i>) or 2 (a yaw
                                     # and a pitch, joint_<i>_yaw and joint_<i>_pitch: the spatial
                                     # arm, docs/spatial.md; gravity off)
    lengths: [100.0, 100.0, 100.0]   # link lengths, n entries [chain unit (mm)]
    gain: 1.0                        # the paper's gain r: command = gain * view error [1/s]
    dt: 0.01                         # control period (the lockstep step of eq. 1) [s]
    mode: lockstep                   # lockstep (eq. 1 exactly) or realtime (free running)
    command_timeout: 0.25            # a joint whose command is older than this is braked [s]
    goal_tolerance: 0.001            # goal reached when the effector is this close [chain unit
                                     # (mm)]
    law: p                           # the module's law: p (the paper's proportional law), pi, pid,
                                     # or boost (p with the alignment boost near the goal; in the
                                     # neighbour topology its alignment sum S travels on two more
                                     # relays)
    ki: 3.0                          # pi, pid: integral gain (relative to gain) [1/s]
    windup: 0.0001                   # pi, pid: the integral term ki z is kept within +- this
                                     # (anti-windup) [rad/s]
    kd: 0.002                        # pid: derivative gain [s]
    tau: 0.1                         # pid: time constant of the derivative's filter [s]
    boost_floor: 0.5                 # boost: the smallest eigenvalue of the alignment matrix S the
                                     # loop is let to see
    boost_near: 0.1                  # boost: the gate, distance to the goal as a share of the
                                     # reach (full boost within it, none beyond twice it)
    autostart: true                  # take the lifecycle transitions configure and activate at
                                     # start (false: the module waits, unconfigured, for `ros2
                                     # lifecycle set`)
    topology: neighbour              # neighbour: a module reads its own joint and its neighbours'
                                     # relays; global: every module reads /joint_states
    join_timeout: 10.0               # lockstep: a module not heard from since the physics started
                                     # may take this long to answer its first state before its
                                     # joint is braked [s]
    delay_margin: 0.5                # realtime: each module bounds its gain so that the loop is
                                     # stable at the age of its view, with this share of the
                                     # closed-form limit (core.delay.delay_safe_gain; 0: off, the
                                     # paper's law at any age)
    relay_hold: 0.0                  # fault injection (neighbour topology): hold each relay value
                                     # this long before sending it, as a slow bus or a module that
                                     # holds its relays would (0: off) [s]
    # joint_limits: (none)           # joint limits, lower and upper: 2 entries (every joint alike)
                                     # or 2 per joint (lower_1, upper_1, lower_2, ...); empty:
                                     # none. No command drives a joint past them: each module
                                     # saturates its own, the physics clamps what it is sent (and
                                     # says so once), the URDF has them (core.limits) [rad]
    # obstacles: (none)              # obstacles, circles in the plane: 3 entries each (x, y, r:
                                     # centre and radius in base_link); empty: none. The physics
                                     # puts them in its world and counts every contact; the modules
                                     # keep clear of them through the self-motion (k_null); the
                                     # physics publishes the set on /mdc/obstacles, and takes a new
                                     # one at run time (core.obstacles) [chain unit (mm)]
    k_null: 2.0                      # the secondary term's gain: each module adds k_null times its
                                     # share of the joint-limit and clearance descent, projected
                                     # into the self-motion (core.secondary; it acts only near a
                                     # limit or an obstacle; 0: off, saturation only) [1/s]

/mdc/physics:
  ros__parameters:
    initial: [-0.017453292519943295, 0.0, 0.0]   # initial joint angles, n * dof_per_module entries
                                     # (spatial: yaw_1, pitch_1, yaw_2, ...) [rad]
    goal: [0.0, 100.0]               # initial goal (x, y) in base_link; the spatial arm also takes
                                     # (x, y, z) [chain unit (mm)]
    state_rate: 100.0                # realtime: physics step and /joint_states rate [Hz]
    min_state_rate: 10.0             # realtime backpressure: when the modules cannot answer every
                                     # state, the physics slows its state rate down to what they
                                     # answer, never below this (at or above state_rate: no
                                     # backpressure) [Hz]
    substeps: 1                      # engine steps per physics step (docs/benchmarks.md, "engine")
    max_joint_speed: 10.0            # commands are clamped to +- this [rad/s]
    max_joint_acceleration: 1000.0   # the joint servos' torque limit (also when braking): each
                                     # motor can accelerate the inertia its joint carries, and its
                                     # own rotor, at this (sim.servo) [rad/s^2]
    servo_time_constant: 0.001       # the joint servos' velocity-loop time constant (sim.servo)
                                     # [s]
    link_mass: 0.1                   # mass of every link [kg]
    length_scale: 0.001              # metres per chain unit in the PyBullet world [m]
    gravity: 9.81                    # gravity along -z (the joint axes); the spatial arm
                                     # (dof_per_module 2) runs with gravity off, without reading it
                                     # [m/s^2]
    gui: false                       # open the PyBullet GUI instead of the headless engine
    startup_timeout: 30.0            # lockstep: wait this long for every module [s]
    marker_rate: 10.0                # rate of /mdc/markers [Hz of (sim) time]
    wait_for: ''                     # lockstep: comma-separated names of nodes (besides the
                                     # modules) whose /joint_states subscription must be matched
                                     # before state 0 (neighbour: a container named here reads it
                                     # for the modules it hosts)

# /mdc/module_<i>: index (1..n) is set per module by the launcher (-p index:=<i>); a section
# such as /mdc/module_2: ros__parameters: {gain: 0.5} would give that module its own values.

/mdc/monitor:
  ros__parameters:
    classify_tol: 0.001              # a mode is marginal when |re| <= this * gain, and oscillatory
                                     # when |im| > this * gain
    motion_tol: 0.001                # a mode moves the effector when |J v| / ||J|| > this
    analysis_rate: 20.0              # realtime: analyse the newest state at most this often (0:
                                     # every state; lockstep analyses every state) [Hz]
