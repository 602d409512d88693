# The biped's one description: every model (Pinocchio, MuJoCo, URDF, the controller's) and
# every node reads its numbers from here. ROS parameter format: `/**` holds the shared robot
# model, one section per node holds that node's settings. Override with
# `--ros-args --params-file other.yaml` or `-p name:=value`.
#
# Source: Bharadwaj & Prateek (2019), "Kinematics and Dynamics of Lower Body of Autonomous
# Humanoid Biped Robot": Table 1 (DH), Table 2 (joint ranges), Table 4 (masses, lengths),
# eqs. 11-15 (the joint sweep).

/**:
  ros__parameters:
    # true: each node's own clock follows /clock (one more /clock delivery per step to each
    # node: lockstep runs slower). A plan's times are the plant's joint_states stamps either
    # way, and the nodes' work runs on those stamps.
    use_sim_time: false
    # Joint order used by every message, array and parameter.
    joint_names:
      - right_hip_pitch
      - right_hip_yaw
      - right_hip_roll
      - right_knee
      - right_ankle
      - left_hip_pitch
      - left_hip_yaw
      - left_hip_roll
      - left_knee
      - left_ankle
    # Table 4: l1..l5 [m] and m1..m5 [kg]. l1 is the lateral hip offset from the torso middle.
    link_lengths: [0.05, 0.02, 0.01, 0.03, 0.02]
    link_masses: [5.0, 3.0, 2.0, 1.0, 0.5]
    # Links are uniform solid cylinders of this radius [m] (the paper gives no inertias).
    link_radius: 0.005
    # Table 1, standard DH A_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i), theta_i = q_i + offset.
    # Each link length l_i fills one DH length: "d" or "a" (the other one is zero).
    dh_theta_offset_deg: [0.0, 90.0, -90.0, 0.0, 0.0]
    dh_alpha_deg: [90.0, -90.0, 90.0, 0.0, 0.0]
    dh_length_axis: [d, d, a, a, a]
    # Joint limits per DH joint [deg] (joint 1 hip pitch, 2 hip yaw, 3 hip roll, 4 knee,
    # 5 ankle). Table 2 labels its rows inconsistently with the DH frames (it calls joint 1
    # "roll" and joint 3 "yaw"); these are its lower-body ranges assigned so that the paper's
    # own sweep (eqs. 11-15, each joint travels its full range in 5 s) stays inside them.
    # The planner's sweep starts on the lower and ends on the upper limits.
    joint_lower_limits_deg: [-45.0, -15.0, 0.0, 0.0, -20.0]
    joint_upper_limits_deg: [45.0, 100.0, 45.0, 120.0, 40.0]
    # Magnitude of gravity [m/s^2], acting along -z of the torso frame.
    gravity: 9.81
    # Every joint's actuator limits: the URDF's <limit effort velocity>; the plant clamps
    # every command to the effort limit, the controller's torque_limit may not exceed it,
    # and no plan may exceed the speed or acceleration limit.
    # 20 N*m is kept: it is headroom, 9x the most any motion here asks (2.2 N*m: the
    # static torques against a 50 N toe force, biped_report's table; the sweep's hip pitch
    # 1.10 N*m, Figs. 9 and 11; the floating squat's knee 2.12 N*m), and an ordinary drive
    # for legs of human masses (11.5 kg each). On links this light it is believable only
    # with the speed a motor can reach bounded, as a real one's is: mujoco_plant's
    # no_load_speed.
    joint_effort_limit: 20.0        # N*m
    joint_velocity_limit: 10.0      # rad/s
    joint_acceleration_limit: 100.0  # rad/s^2
    # fixed: the torso is welded to the world, as in the paper (its results, bit for bit).
    # floating: the torso is a free body, each leg ends in a flat foot, and the robot stands
    # on a ground plane with friction (the whole-body controller's model).
    base: fixed                 # fixed | floating
    # Torso box [m], x forward, y left, z up, centred on the torso frame (the paper's base,
    # the middle of the torso): 12 cm wide spans both hips (+-l1) with 1 cm to spare, half
    # that deep and high. Drawn in both bases; the free torso's inertia is this uniform box.
    torso_size: [0.06, 0.12, 0.06]
    # The paper gives no torso. Table 4's leg (11.5 kg) is a human leg's share of body mass
    # (0.161 in Winter, Biomechanics and Motor Control of Human Movement, Table 4.1) for a
    # 71 kg body, and its m1 (5 kg per side, the torso middle to the hip) already is the
    # pelvis (0.142, 10.1 kg). The free torso is the trunk segment above it, Winter's abdomen
    # (0.139 x 71.4 = 9.9 kg), not a whole upper body (HAT 0.678, 48 kg): standing on one
    # foot at the zero pose, the stance hip roll carries the torso and the swing leg 1-2 l1
    # to the side, 16.7 N*m with 10 kg but 35.6 N*m with 48 kg, beyond joint_effort_limit.
    torso_mass: 10.0            # kg
    # Flat foot box [m]: length (x), width (y), height (z) at the zero pose, the ankle end
    # (DH frame 5) on the middle of its top face, so the sole is level when the leg is
    # straight. The paper gives no foot. Length 5/8 of the leg (0.08 m, hip to ankle end at
    # the zero pose), the proportion of small humanoid robots (a human foot, ~0.3 of the hip
    # height, leaves this 1 cm-scale robot +-1.2 cm for its centre of pressure); 3 cm wide,
    # leaving 7 cm between the feet (2 l1 - width, which must stay positive); a 1 cm sole.
    foot_size: [0.05, 0.03, 0.01]
    # Winter's foot share (0.0145 x 71.4 kg = 1.04 kg) less Table 4's m5 (0.5 kg, the link
    # that ends at the ankle end): the rest of the foot, the sole box.
    foot_mass: 0.54             # kg
    # Contact: each sole box on the ground plane (MuJoCo: box-plane contact, up to four
    # points at the sole's corners, point contacts with Coulomb friction, the same four
    # corners a whole-body controller's contact model uses). Rubber soles on a hard floor.
    ground_friction: 0.8
    # Any robot: a URDF file runs every node on that robot (fixed base) instead of the biped
    # above (empty); robot_joints / robot_hold: comma-separated patterns of the joints that
    # move / are held fixed at zero (Panda: robot_hold: panda_finger_joint*). Or the URDF
    # itself as robot_description (robot_state_publisher's parameter), or a topic to read it
    # from at start-up as robot_state_publisher publishes it (robot_description_topic:
    # robot_description): give one of the three.
    robot_description_file: ''
    robot_description: ''
    robot_description_topic: ''
    robot_joints: ''
    robot_hold: ''

mujoco_plant:
  ros__parameters:
    mode: lockstep              # lockstep | realtime
    timestep: 0.001             # s (1 kHz)
    real_time_factor: 1.0       # realtime mode only
    command_timeout: 0.05       # s (wall) without a command before a warning (lockstep: holding)
    # Lockstep: at start-up wait this long (wall) for a controller before running passive.
    controller_wait: 10.0       # s
    # Start stepping only once this node (a recorder) reads joint_states, so that its bag
    # holds the run from t = 0 (the streams are volatile); '' = wait for nobody. biped_launch
    # and the launch file set it to bag_recorder when they record.
    recorder: ''
    timeout_damping: 0.05       # N*m*s/rad joint damping of the lone plant's passive dynamics
    # The node whose effort_commands this plant obeys, by name (relative: in the plant's
    # namespace). The first node of this name to match is the controller; every other
    # writer of effort_commands is ignored and named once in the log. A name is not a
    # credential: this keeps a stray node or a second controller off the loop, not an
    # attacker (that needs DDS security).
    controller_name: computed_torque_controller
    # Once the controller is lost (silent past its liveliness lease, killed, gone):
    # hold = lockstep freezes sim time until a controller answers (a debugger's pause, a
    # restart), realtime keeps holding the posture; passive = zero torque + timeout_damping
    # (lockstep: paced at real time x real_time_factor).
    controller_loss: hold       # hold | passive
    # Realtime: a command is applied for at most command_age after it arrived, in wall time
    # and in sim time (a plant catching up after it was starved itself takes many steps
    # within one wall ms: one torque over all of them would be open loop); then the plant
    # holds the position of that moment (gravity compensated, critically damped at
    # hold_frequency_hz) instead of applying a stale torque open loop or letting the legs
    # fall: a starved controller finds the robot where it left it. On links this light a
    # torque held a few tens of ms too long reaches several rad/s, and at f_n = 10 Hz the
    # loop tolerates about 10 ms of delay: a command must not outlive a few 1 ms steps.
    command_age: 0.003          # s (wall and sim)
    hold_frequency_hz: 5.0      # Hz
    # The floating base's hold keeps the joint torques of its start (they carried the robot
    # on its feet) and adds a joint PD: a fixed base's gravity compensation has no meaning for
    # a robot the ground carries. Measured stable from 15 to 30 Hz (stopped mid-sway, at any
    # time); at 5-10 Hz the robot sags and falls, at 40 Hz the 1 ms step makes it ring.
    floating_hold_frequency_hz: 20.0   # Hz
    viewer: false
    # The live view (biped_view, biped_launch --view) reads a copy of the newest state, this
    # many a second at most, instead of every step's (0: none).
    view_rate: 60.0             # Hz (wall): twice the page's 30 a second
    # Live frames for RViz and Foxglove: /tf with every state and /tf_static once
    # (transient-local), robot_state_publisher's frame names, each after frame_prefix
    # (e.g. r1/ for several robots; /tf is global, not namespaced).
    publish_tf: true
    frame_prefix: ''
    # The sweep starts and ends exactly on the joint limits, so the hard stops sit this far
    # outside them [deg]; otherwise a constraint force fights the controller at both ends.
    # The stops are as stiff as MuJoCo integrates stably at the timestep (a time constant of
    # two timesteps, critically damped, impedance 0.99-0.9999: biped_sim/mjcf.py); MuJoCo's
    # default (0.02 s, 0.9-0.95) lets joint_effort_limit push the ankle 5 rad into its stop.
    hard_stop_margin_deg: 5.0
    # The drives' torque-speed line: at the effort limit a drive's torque falls with speed
    # (its motor's back-EMF) to nothing at this speed. Without it a saturated command would
    # spin the ankle (7e-5 kg m^2 about its axis) at 2.9e5 rad/s^2, 17 deg within one 1 ms
    # step, over its stop; bounded, a joint moves at most no_load_speed * timestep per step
    # (0.69 deg), and a driven joint stays within hard_stop_margin_deg + 1 deg. Above
    # joint_velocity_limit so that plans keep their torque: at 10 rad/s a drive still has
    # 3.3 N*m, 1.5x the most any motion asks. Below its limit a drive applies the command
    # exactly (biped_sim/drive.py).
    no_load_speed: 12.0         # rad/s
    # Optional "nonlinear disturbance" (paper section VII) for the studies:
    # tau_d = amplitude * (1 + 0.5 sin(q)) per joint [N*m]; zeros disable it.
    disturbance_amplitude: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    # The plant's link masses = link_masses * plant_mass_scale (model mismatch studies).
    plant_mass_scale: 1.0
    # Stop stepping at this sim time [s] and say so (biped_launch --duration); 0 = never.
    end_time: 0.0
    # Realtime mode: run the process under SCHED_FIFO at this priority (1-98; needs root,
    # CAP_SYS_NICE or an rtprio limit, else a warning); 0 = normal scheduling.
    realtime_priority: 0
    # Realtime mode: for this long before each step's deadline the stepping thread polls for
    # commands instead of blocking (a blocked thread wakes late on a virtual machine, and
    # the controller's answer would lose that time: bench/RESULTS.md); 0 = block until the
    # deadline.
    deadline_spin: 0.0003       # s (wall), about a third of a core at 1 kHz
    # Realtime mode: bound every CPU's wake-up latency [us] while the plant runs (a PM QoS
    # request on /dev/cpu_dma_latency, as cyclictest makes; needs root). 0 keeps idle CPUs
    # polling, so that a process sleeping between steps finds its caches warm: on a virtual
    # machine this is what lets 1 kHz answers arrive in time. Costs power; -1 = no request.
    cpu_latency_us: -1
    # Floating base: a deterministic push on the torso's centre of mass (world axes [N]),
    # from push_start for push_duration [s] of sim time; zeros = none. A push from the `push`
    # topic (geometry_msgs/WrenchStamped) acts for push_duration too.
    push_force: [0.0, 0.0, 0.0]
    push_start: 0.0
    push_duration: 0.1

computed_torque_controller:
  ros__parameters:
    # K_p = wn^2, K_v = 2 zeta wn with wn = 2 pi natural_frequency_hz (eqs. 16-17). The
    # sweep excites well under 0.5 wn, as the paper requires.
    natural_frequency_hz: 10.0  # Hz
    damping_ratio: 1.0
    integral_gain: 0.0          # 1/s^3, 0 = partitioned PD (the paper's law)
    integral_limit: 0.05        # rad*s, anti-windup clamp on the integrated error
    torque_limit: 20.0          # N*m, symmetric saturation, at most joint_effort_limit
    # The plant's timestep [s]: the gains must keep the sampled loop stable (f_n below half
    # of the Jury limit, 65.9 Hz at 1 kHz and zeta = 1); -p timestep:=... sets both nodes.
    timestep: 0.001
    # After a gap of this much sim time between answered states, a restart or a reset, the
    # reference blends from the measured state (position, velocity, the acceleration of the
    # torque applied) back onto the plan over reengage_duration: no torque step.
    reengage_gap: 0.02          # s
    reengage_duration: 0.5      # s
    # Before its first command to a plant, wait (at most 5 s) until this node (a recorder)
    # reads joint_states and every reader of this node's topics is matched, so that its bag
    # holds the first commands too (the streams are volatile); '' = wait for nobody.
    # biped_launch and the launch file set it to bag_recorder when they record.
    recorder: ''
    # The controller's model masses = link_masses * model_mass_scale (mismatch studies).
    model_mass_scale: 1.0
    state_timeout: 0.1          # s (wall) without joint_states before a warning
    # Wait this long (wall) for the first plan before holding the start posture instead.
    plan_timeout: 15.0          # s
    # Run the process under SCHED_FIFO at this priority (1-98, as the plant's); 0 = normal.
    realtime_priority: 0
    # Bound every CPU's wake-up latency [us] while the controller runs (as the plant's).
    cpu_latency_us: -1

trajectory_planner:
  ros__parameters:
    # The paper's sweep (eqs. 11-15) runs every joint of both legs from its lower to its
    # upper limit (joint_lower_limits_deg, joint_upper_limits_deg above) in sweep_duration.
    sweep_duration: 5.0         # s
    sweep_start_time: 0.0       # s, sim time of the first knot
    move_duration: 2.0          # s, duration of a move to a goal from joint_goal
    # The follow_joint_trajectory action, with JointTrajectoryController's defaults: its
    # feedback and tolerance checks (action_monitor_rate), the time a goal may take after
    # its end to reach its goal tolerances (goal_time; 0: no limit) and every joint's goal
    # velocity tolerance (stopped_velocity_tolerance).
    action_feedback_rate: 20.0  # Hz (wall clock)
    goal_time_tolerance: 0.0    # s
    stopped_velocity_tolerance: 0.01  # rad/s
    # At start-up the planner looks this long (wall) for the states of a plant that already
    # runs. A state past t = 0 means a run under way (the planner was restarted): the plan in
    # force stays, nothing is published, and the next request starts from the robot's state.
    # No state: a run that has not begun, which gets the sweep. Long enough for discovery on
    # a loaded machine (a running plant's first state reached a new planner after 1 s at load
    # 13 on 2 cores); 0 publishes the sweep at once, whatever runs.
    start_wait: 2.0             # s (wall)
    # A joint_trajectory with more points is refused in one line. Each point is a knot of the
    # plan: ~1.9 kB in the planner and in the controller (its sampler's coefficients), 248 B
    # on joint_reference; 10,000 points are accepted in about 0.1 s (bench/RESULTS.md).
    max_trajectory_points: 10000
    # Floating base: the motion the whole-body controller tracks (stand, sway, squat, ...).
    motion: stand
    # A robot from its URDF (robot_description_file): a YAML file of joint: position where
    # its sweep starts; empty: the middle of every joint's range.
    start_posture: ''
