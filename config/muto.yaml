# Robot configuration: Yahboom Muto class 18-DoF hexapod.
#
# Hand-written and commented; no tool ever rewrites this file. Machine-written
# calibration (servo offsets, IMU bias) lives in a separate file, see
# `calibration_file` below.
#
# Units are in the key names (_mm, _deg, _s, _hz, _kg ...). Angles are model
# joint angles unless said otherwise (see docs/conventions.md):
#   coxa  + = leg swings counter-clockwise seen from above (about body +z)
#   femur + = femur goes down   (vendor convention)
#   tibia + = knee opens, foot moves outward (vendor convention)
# All-zero pose: coxa straight out, femur horizontal, tibia straight down.
# Items marked VERIFY ON ROBOT are not settled by any source.
schema_version: 1
name: muto

geometry:
  # Vendor library geometry (muto_hexapod_lib 1.2.3). The paper rounds the
  # links to 50 / 75 / 140 mm.
  coxa_axis_offset_mm: 27.5   # body mount point -> coxa rotation axis, along the leg yaw
  coxa_mm: 50.59              # coxa axis -> femur axis
  femur_mm: 72.60             # femur axis -> tibia axis
  tibia_mm: 134.5             # tibia axis -> foot centre
  foot_radius_mm: 6.0         # rubber foot, used by the simulator
  # Body frame {c}: +x right, +y forward, +z up, origin at the body centre in
  # the plane of the coxa joints. yaw_deg is the direction the leg points in
  # the all-zero pose, counter-clockwise from +x. Corner legs point 45 deg off
  # the lateral axis (the yaw that reproduces the vendor's corner foot radius).
  legs:
    - {name: RF, mount_mm: [31.12, 83.07], yaw_deg: 45}
    - {name: RM, mount_mm: [53.4, 0.0], yaw_deg: 0}
    - {name: RR, mount_mm: [31.12, -83.07], yaw_deg: -45}
    - {name: LR, mount_mm: [-31.12, -83.07], yaw_deg: -135}
    - {name: LM, mount_mm: [-53.4, 0.0], yaw_deg: 180}
    - {name: LF, mount_mm: [-31.12, 83.07], yaw_deg: 135}

joint_limits_deg:             # vendor library limits, model joint angles
  coxa: [-45, 45]
  femur: [-45, 75]
  tibia: [-60, 60]

# Standing pose: the stance the controller stands and walks on.
# The vendor's pose (0, -30, -15) (ride height ~94 mm, feet at radius ~229 mm
# middle / ~259 mm corner) leaves the femur only 15 deg from its -45 deg limit:
# ~13-18 mm of foot lift and +-5 deg of body tilt (about 1 deg while walking).
# On a roof that is too little, so the default is a wider, taller "roof stance"
# (0, -12, 10): ride height ~110 mm, feet at ~253 mm (middle) / ~283 mm
# (corners), ~36-46 mm of foot lift, ~46 mm of outward reach (tibia limit) and
# +-11 deg pitch / +-10 deg roll of posture range (checked by
# tests/test_kinematics.py::test_roof_stance_has_posture_and_swing_headroom).
# Femur holding torque rises ~25% over the vendor pose (lever ~123 mm vs 98 mm),
# about 0.3 of stall in tripod stance. `hexapod kinematics --pose 0 -30 -15`
# shows the vendor pose.
standing_pose_deg: [0, -12, 10]

servos:
  # Servo id = leg * 3 + joint + 1 (vendor). Rows follow geometry.legs.
  # A user reports legs 4 and 5 physically swapped: VERIFY ON ROBOT.
  ids:
    - [1, 2, 3]
    - [4, 5, 6]
    - [7, 8, 9]
    - [10, 11, 12]
    - [13, 14, 15]
    - [16, 17, 18]
  # servo command (deg) = sign * model angle (deg) + zero_deg + calibration offset
  # Femur/tibia signs follow the vendor command convention. The coxa sign per
  # leg is not documented: VERIFY ON ROBOT (step one coxa with
  # `hexapod calibrate` and watch which way it turns).
  sign:
    coxa: [1, 1, 1, 1, 1, 1]
    femur: [1, 1, 1, 1, 1, 1]
    tibia: [1, 1, 1, 1, 1, 1]
  zero_deg:
    coxa: [0, 0, 0, 0, 0, 0]
    femur: [0, 0, 0, 0, 0, 0]
    tibia: [0, 0, 0, 0, 0, 0]
  command_range_deg: [-90, 90]   # int8 degrees accepted by the 0x41 / 0x40 frames
  resolution_deg: 1.0            # the bus takes whole degrees
  stall_torque_nm: 3.4           # 35 kg.cm class
  no_load_speed_dps: 400         # ~0.15 s / 60 deg at 7.4 V (datasheet class figure)

# Machine-written calibration (servo offsets, IMU bias/level). Relative paths
# are relative to this file. Missing file = all offsets zero.
calibration_file: muto.calibration.yaml

imu:
  # Rotation from the IMU chip frame to the body frame {c}, as a 3x3 matrix
  # whose rows are the body x, y, z axes expressed in chip axes.
  # VERIFY ON ROBOT (depends on how the board is mounted).
  chip_to_body: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
  rate_hz: 200
  accel_range_g: 4
  gyro_range_dps: 500

# Mass model. The robot mass is not published: weigh yours and edit. The
# defaults are estimates (body with Jetson Nano, board and 2S pack).
mass:
  body_kg: 1.10
  coxa_kg: 0.060     # per leg, includes the coxa servo
  femur_kg: 0.070    # includes the femur servo
  tibia_kg: 0.040    # includes the tibia servo
  body_size_mm: [140, 200, 60]   # box used for the body inertia (x, y, z)
  cog_offset_mm: [0, 0, 0]       # centre of gravity in {c}

loop:
  rate_hz: 100
  # State machine (firmware_py/controller.py).
  stand_joint_speed_dps: 60   # joint speed limit while standing up / sitting down
  sit_ride_height_mm: 30      # body height when sat (the body box rests on the ground)
  crouch_drop_mm: 10          # body lowered by a supervisor "crouch" (femur limit: <= ~15)
  calibration_timeout_s: 10   # arming gives up if the IMU does not calibrate/converge
  command_ttl_s: 0.5          # a walk command without its own ttl expires after this
  command_ttl_max_s: 1.0      # ... and none lives longer than this, whatever ttl it asks for
  require_joint_readback: true  # stand up only from joint angles read back from the servos
                              # (never from a guessed pose: a robot left standing would drop)
  readback_interval_s: 0.25   # joint read-back period while disarmed/calibrating: one read of
                              # 18 servos takes ~26 ms on the Muto bus (> a 10 ms tick), so
                              # each read costs one skipped tick; never read while on the feet
  readback_max_age_s: 1.0     # the read-back that starts the stand-up ramp is at most this old
  imu_stale_s: 0.1            # no new IMU sample for this long = an IMU failure (supervisor);
                              # the IMU must sample faster than 1 / imu_stale_s
  compensation_overflow: shift  # walking, the joints leave little room to tilt the body:
                                # shift = do the rest of the posture correction as a body
                                # shift with the same CoG effect | clip = drop it
  sit_torque_off_max_pitch_deg: 3   # sitting down on a roof steeper than this (estimated
                              # pitch): the feet stay put and the robot holds its stance, torque
                              # ON (the sitting pose pushes the feet out and drops the body: 35
                              # mm downhill on 2/12; torque off lets it slide); up to it: the
                              # sitting pose, then torque off. The operator's disarm always cuts
                              # the torque (the emergency stop).
  sit_in_place_drop_mm: 0     # ... and lowers the body by up to this much (tilt relaxed, CoG kept):
                              # every joint motion on a steep roof lets the feet slip (sim,
                              # 7/12: 0 mm -> ~1 mm, 38 mm -> ~9 mm; docs/method.md), so 0: hold

gait:
  type: tripod            # tripod | wave | ripple
  swing: bezier           # bezier | semicircle (the paper's baseline)
  period_s: 0.8           # one full cycle (both tripods swing once)
  duty_factor: 0.5        # fraction of the cycle a foot is in stance (tripod: 0.5)
  swing_height_mm: 25     # h: the true maximum of the swing curve (paper: "maximum height").
                          # Limited by the femur: ~38 mm of lift at the roof stance, so 25 mm
                          # leaves room for posture tilt; the vendor pose allows only ~15 mm.
  max_stride_mm: 60       # s is limited to this
  max_speed_mps: 0.12
  max_yaw_rate_dps: 30
  accel_mps2: 0.1         # commanded-velocity ramp (smooth start and stop)
  bezier_control: matched # matched: horizontal foot velocity continuous at lift-off and
                          # touch-down | paper: eq. 16-17 points (s/4, 3s/4)
  yaw_accel_dps2: 60      # yaw-rate ramp
  failed_leg: -1          # leg index marked failed (-1: none): five-leg gait, leg parked
  five_leg_shift_mm: 20   # five-leg gait: body shifted away from the failed leg
  five_leg_park_lift_mm: 60   # five-leg gait: failed foot parked this far above ground
  stance_height_mm: 0     # body height while standing/walking, same foot radius; 0: the
                          # standing pose (~94 mm). Taller gives the femur room to lift the
                          # feet and tilt the body together (see firmware_py/controller.py)
  min_swing_time_s: 0.3   # no swing quicker than this: wave / ripple / five-leg gaits
                          # stretch their cycle (servo speed ~400 deg/s)
  heading_hold_gain: 1.0  # 1/s: hold the heading (estimated yaw) while walking straight
                          # with no yaw rate commanded; 0 = off
  stop_in_place_pitch_deg: 10  # on a roof steeper than this (the support plane) a stop
                          # lifts no foot again: the swinging feet land and the body stops
                          # on six feet where they are, not on the neutral footholds (each
                          # extra step slips: 15 mm down a 7/12 roof for a stop from a walk)

posture:
  controller: fuzzy       # fuzzy | baseline (fixed-gain PD) | off
  # Paper table 2: consequent levels (up, up-up, up-up-up, up-up-up-up).
  levels:
    kp_x: [0.05, 0.10, 0.15, 0.20]
    kp_y: [0.20, 0.30, 0.40, 0.50]
    kd_x: [0.05, 0.07, 0.09, 0.15]
    kd_y: [0.05, 0.07, 0.09, 0.15]
  # Paper table 3: level index 1..4 by (rate of error: rows --, -, 0, +, ++;
  # error: columns --, -, 0, +, ++). Large errors -> small gains.
  rules:
    - [1, 2, 3, 2, 1]
    - [2, 3, 4, 3, 2]
    - [3, 4, 4, 4, 3]
    - [2, 3, 4, 3, 2]
    - [1, 2, 3, 2, 1]
  error_range_mm: 30      # universe of e: the "++" set peaks here
  rate_range_mmps: 100    # universe of de/dt
  max_compensation_deg: 12
  baseline: {kp: 0.5, kd: 0.15}   # the paper's fixed-gain PD
  # Choices the paper leaves open (reasons in firmware_py/posture.py, fuzzy.py):
  # Gains are in the paper's units: Kp deg per mm of CoG error, Kd deg per mm/s.
  law: incremental        # incremental: d(angle)/dt = Kp e + Kd de/dt (no steady-state
                          #   error on a slope) | positional: angle = Kp e + Kd de/dt (eq. 11-12)
  pairing: own_axis       # own_axis: x gains scheduled by (e_x, de_x), y by (e_y, de_y)
                          #   | cross_axis: x gains by (e_y, de_y), y gains by (e_x, de_x)
  ideal_cog: nominal      # nominal: centroid of the standing footprint | footprint: of the
                          #   six current feet | stance: of the stance feet (sways every step)
  pivot: ground           # ground: rotate about the footprint centroid at foot height (levels
                          #   the body AND moves the CoG uphill) | body: about the body origin
  derivative_cutoff_hz: 5 # first-order low-pass on de/dt
  max_rate_dps: 30        # slew limit of the compensation angles
  hold_deadband_deg: 1.0  # standing still, the compensation changes only once its target is
                          # this far from what is applied: IMU noise through the posture loop
                          # dithers the joints by a servo step (1 deg), and every dither lets
                          # the feet creep down a steep roof (7/12: 35 mm in 8 s; docs/method.md)

attitude:
  # Mahony filter on accel + gyro (+ mag for yaw), firmware_py/attitude.py.
  kp: 1.0                 # 1/s accel correction gain (tilt time constant ~ 1/kp s)
  ki: 0.02                # 1/s^2 gyro-bias integral gain while running
  calibration_time_s: 2.0 # gyro bias averaging while standing still
  still_gyro_dps: 2.0     # calibration restarts if a gyro sample leaves the mean by this
  still_accel_mps2: 0.3   # ... or an accel sample leaves the mean by this
  accel_reject: 0.15      # no accel correction while | |a|/g - 1 | exceeds this
  converge_tol_deg: 1.0   # converged: accel tilt and estimate agree within this ...
  converge_time_s: 0.5    # ... for this long (arming condition)
  use_mag: false          # magnetometer corrects yaw only (never tilt)
  mag_kp: 0.5             # 1/s

# Safety supervisor (firmware_py/supervisor.py): thresholds for hold / crouch /
# sit / disarm decisions. Tilt = the larger of |pitch| and |roll| of the body.
supervisor:
  # Tipping is judged against the support, not gravity (firmware_py/slope.py): the body's
  # tilt relative to the plane through the stance feet, and the stability margin below.
  tilt_crouch_deg: 30     # body vs support plane: hold and crouch above this (clears below)
  tilt_sit_deg: 40        # body vs support plane: sit down and latch above this
  # The support plane against gravity is the estimated roof pitch.
  rated_pitch_deg: 32     # rated roof pitch: 7/12 (30.3 deg) + 1.7 deg for the pitch
                          # estimate's error (IMU misalignment and bias). On 8/12 walking
                          # diagonally up and turning fell in the sim, at a 35 deg rating too
                          # (docs/results.md "Envelope after part A"). Beyond it fault
                          # "slope": only straight uphill, no turning, no stand-up
  rated_pitch_ticks: 50   # the ratings see the roof pitch through a filter of this many
                          # ticks on the feet (walking rocks the body +-2 deg per step)
  rated_turn_pitch_deg: 4 # turning slides the robot down a steeper roof (tripod, a full
                          # turn in place: 54 mm on 1/12 = 4.8 deg, 0.48 m on 6/12;
                          # docs/results.md "Envelope"): fault "slope_turn", no yaw rate
  rated_across_pitch_deg: 8   # walking along the contour slides it down a steeper roof
                          # (51 mm per metre on 2/12 = 9.5 deg, 0.25 m on 6/12): a walk whose
                          # path crosses a slope steeper than this is refused ("slope_across")
  slope_sit_deg: 45       # support steeper than this is no roof to stand on (tipping over,
                          # falling): sit down (in place) and latch "tilt"
  # Slip (firmware_py/slip.py): the IMU's acceleration down the fall line against the
  # gait's twist, through a velocity filter; its downhill residual, integrated over a leaky
  # window, above slip_distance_mm latches "slip" (HOLD: stop walking, feet held).
  slip_tau_s: 0.2         # velocity filter: follows the commanded twist at this time constant
  slip_bias_s: 1.0        # the acceleration's slow mean (attitude error, filter lag) is removed
  slip_window_s: 0.5      # leaky window of the residual downhill travel
  slip_distance_mm: 80    # walking: fault above this (normal walks: <= 62 mm; docs/method.md)
  slip_distance_still_mm: 15  # standing still (gait stopped 2 s): fault above this
  margin_min_mm: 0        # stability margin below this ...
  margin_ticks: 5         # ... for this many ticks in a row: hold (latched)
  ik_fault_ticks: 5       # IK unreachable / at a joint limit this many ticks: hold (latched)
  imu_fault_ticks: 5      # consecutive IMU read failures: sit (latched)
  bus_fault_ticks: 3      # consecutive servo-bus write failures: hold, targets frozen (latched)
  battery_low_v: 6.6      # 2S pack: sit (latched) below this ...
  battery_ticks: 100      # ... for this many ticks in a row
  battery_unknown_ticks: 1000   # no battery reading this long (10 s): stop walking (HOLD)
  tracking_tol_deg: 15    # hexapod run reads the joints back on the feet: a leg this far
  tracking_reads: 3       # from its targets in 3 more reads than on target: hold (latched)
                          # (servo lag at gait speeds: a few degrees; VERIFY ON ROBOT)

# Touch-down detection with foot contact sensors (firmware_py/touchdown.py). The Muto
# has no foot sensors, so it is off; the simulator has them (hexapod experiment
# transitions --footholds contact), and a robot with foot switches added turns it on
# (the HAL then needs a hal.FootContacts).
touchdown:
  enabled: false
  search_speed_mps: 0.1   # a foot that finds no ground at touch-down is lowered this fast
                          # (the gait pauses meanwhile) ...
  reach_mm: 40            # ... down to this far below the stance plane (leg range), then
                          # the body is lowered (a translation: it never leans toward a
                          # foot that is still probing) ...
  max_depth_mm: 55        # ... until the foot is this far below the feet on the ground: no
                          # ground there stops the walk (fault "foothold": an edge, a hole)
  max_rise_mm: 30         # no foot stands higher than this above it (femur range ~36 mm)
  retreat_mm: 50          # the body leans this far away from a foot that probes / found
                          # nothing (the CoG never heads for an unfelt foothold)
  accept_from: 0.5        # contacts from this fraction of the swing on are a touch-down
                          # (earlier ones are the lift-off scraping the roof)
  level_rate_mps: 0.05    # the body follows the mean plane of the footholds at this rate
  level_to_probe: false   # true: ... including a foot still probing (it leans toward an unfelt
                          # foothold; ridges crossed in the sim: 12 vs 9 of 20 on the old model,
                          # 3 vs 15 of 20 on the new defaults: docs/results.md)
  range_margin_mm: 5      # with the ground model the levelling sets the body height so
                          # the offsets left (a crease under the body) stay this far
                          # inside -reach..max_rise
  limit_wait_s: 0.2       # a searching foot with no travel left (its leg and the body at
                          # their limits) waits this long for a contact before it is missing
  hold_check_s: 0.2       # for this long after a foot's stance begins (it takes the load),
                          # while three or fewer feet are down (a tripod's other set up) ...
  hold_open_s: 0.17       # ... its contact open this long in all means it has no ground (a
                          # foot on the very edge of an eave): it is missing, the feet in the
                          # air go back down (fault foothold). 0 s check: off. A trade
                          # (docs/results.md "The eave with the ground model"): 0.12 s also
                          # stopped 3-4 of 10 climbs of ridge-30/0 (sim, FSR model), the
                          # edge feet read open 0.17-0.2 s. VERIFY ON ROBOT with its sensors
  back_speed_mps: 0.3     # the feet in the air then go straight down this fast, from where
                          # their frozen swing left them (up to ~30 mm past their lift-off;
                          # a foot that lands there is support with no hold check of its own)
  on_missing: stop        # stop | continue: walk on with a foot that found no ground
  fault_ticks: 5          # contact reads failing this many ticks in a row: fault "contacts"

# The ground model (firmware_py/ground_model.py): planar facets of the ground the feet
# have felt, in a world frame kept by leg odometry; a swing flies to the ground the model
# expects at its touch-down point, and only surprises need a touch-down search. Needs
# touchdown.enabled (foot contact sensors): the Muto as shipped has none, so it is off and
# every foot lands on the gait's plane (hexapod experiment transitions --footholds model).
ground_model:
  enabled: false
  facet_tol_mm: 8         # a touch-down this close to a facet's plane belongs to it; further
                          # from every facet it starts a new one (a crease or step, felt)
  replace_radius_mm: 30   # a touch-down replaces older points of other facets this close in
                          # plan (a wrong contact is overwritten by the next one there)
  blend_band_mm: 60       # between two facets (nearest points within this of each other) a
                          # crease's shape decides: the lower plane at a ridge, the higher at
                          # a valley; planes that do not cross there are a step
  prior_weight: 0.1       # a new facet's slope prior (its parent's slope) weighs like 0.1
                          # points 0.1 m from the centroid (one or two points fix no slope)
  memory: 48              # touch-down points kept (8 gait cycles of 6 feet) ...
  forget_distance_m: 0.8  # ... and only within this of the body
  gap_s: 0.1              # not on its feet this long (sat down, disarmed): start afresh
  relocalize_gain: 0.5    # a touch-down on known ground corrects this much of the height
                          # drift of the leg odometry (feet slipping down a roof)
  level_rate_mps: 0.1     # the body follows the mean plane of the ground under and ahead of
                          # the feet this fast (touchdown.level_rate_mps without the model)
  level_ahead: true       # the levelling counts a swinging foot where it will land (the
                          # body turns to the ground ahead before the foot is down) ...
  ahead_margin_mm: 50     # ... while the stability margin is above this (leaning ahead
                          # tips the CoG over a crest: falls on ridge-30/-30 without it)
  max_crease_deg: 40      # a crease sharper than this (change of surface direction) stops
                          # the walk when felt (fault crease): the 60 deg ridge of a 30 deg
                          # roof tipped the robot over it (1 of 10 runs at 50 deg, none at
                          # 40). The paper's ridge is a 30 deg change, its valley 45 deg:
                          # beyond this rating (it is not crossed yet, docs/results.md)
  crease_slow_deg: 15     # while a crease of this much or more is known ...
  crease_speed: 1.0       # ... walk at this fraction of the commanded speed: a shorter
                          # stride spans less height under the body. 0.7 until the touch-down
                          # wait (limit_wait_s): since then it buys no crossing and costs
                          # 1.5-1.8 s on the ridges (docs/results.md "The ground model")
  rise_until: 0.4         # a swing to higher ground is there by this fraction of the swing
  drop_from: 0.5          # a swing to lower ground goes down only from this fraction on (it
                          # clears the crest it steps over)
  swing_rate_mps: 0.3     # a swing's height follows a changed expectation at most this fast

# The simulator's model of what no data sheet settles (sim_hal/ only; the robot never reads
# it). Every default is argued in docs/simulation.md "Fidelity parameters";
# `hexapod experiment sensitivity` measures how much each result depends on it.
sim:
  contact_timeconst_s: 0.01       # rubber foot cap: 4 physics steps, not MuJoCo's 2-step floor
  contact_dampratio: 1.0          # the pad + leg do not bounce
  contact_solimp: [0.9, 0.95, 0.001]
  contact_noslip_iterations: 10   # MuJoCo's noslip post-solver: a foot below the friction
                                  # limit sticks (0: MuJoCo's soft friction, a loaded foot
                                  # creeps ~0.3 mm/s on 7/12; docs/simulation.md)
  servo_saturation_error_deg: 5.0 # P gain: stall torque at 5 deg error
  servo_deadband_deg: 0.1         # +- (1-2 us of a ~11 us/deg servo pulse)
  servo_backlash_deg: 1.0         # total gear play (a 1 deg reversal does not move the horn)
  servo_armature_kgm2: 0.003      # coreless rotor ~0.5 g cm^2 x (250:1)^2
  servo_frictionloss_nm: 0.03
  servo_rated_voltage_v: 7.4      # stall torque / no-load speed are quoted at the 2S nominal
  servo_stall_current_a: 2.5      # per servo at stall
  servo_mass_kg: 0.05             # 35 kg.cm class bus servo with case
  servo_masses_at_joints: true    # each servo on its joint axis, on the proximal link
  mass_scale: 1.0                 # simulated masses only (the controller keeps mass:)
  battery_open_circuit_v: 7.8     # 2S Li-ion, mid charge
  battery_resistance_ohm: 0.15    # 2 cells x ~50 mOhm + wiring, connectors, switch
  idle_current_a: 0.8             # Jetson Nano (~5 W) + board, through the regulators
  bus_latency_ms: 12.0            # host write -> servo set point: wire 7.3 + USB + board
  bus_jitter_ms: 4.0              # + uniform 0..4 ms (USB frames, non-RT Linux)
  imu_position_mm: [0, -20, 45]   # external IMU on the top deck (VERIFY ON ROBOT)
  imu_accel_bias_mg: 10           # std per axis after `hexapod calibrate imu` (level)
  imu_accel_scale: 0.005          # ICM-20948 sensitivity initial tolerance +-0.5 %
  imu_gyro_scale: 0.01            # gyro scale error std
  imu_misalignment_deg: 0.5       # std per axis (cross-axis +-2 % and the mounting)

# Hardware drivers (the simulator ignores this section).
hardware:
  board:
    port: /dev/muto           # udev rule in systemd/ names the CH340 (1a86:7523)
    baudrate: 115200
    write_timeout_s: 0.05
    read_timeout_s: 0.1
    inter_frame_gap_s: 0.001  # vendor sleeps 1 ms; back-to-back frames: VERIFY ON ROBOT
    torque_all_id: 0xFE       # PDF example sends 0x00: VERIFY ON ROBOT
    time_unit_s: 0.001        # time field assumed ms: VERIFY ON ROBOT
    low_latency: true
    # 0x28 calibration offsets: "board" = stored on and applied by the board (the
    # vendor way); "host" = the driver adds them to each command (board offsets
    # should then be 0). Whether the board applies them: VERIFY ON ROBOT.
    offset_mode: board
    offset_unit_deg: 0.088    # ~0.088 deg per offset unit (library): VERIFY ON ROBOT
    reconnect_interval_s: 0.5 # after the USB device vanished, retry opening at most this often
  imu:
    chip: icm20948            # icm20948 | mpu9250
    i2c_bus: 1                # /dev/i2c-1 (header pins 3/5)
    address: 0x68             # 0x68 or 0x69
    retries: 3
    dlpf_hz: 50

# Foot sensors (an add-on: the stock Muto has none). drivers/README.md "Foot sensors"
# has the wiring. kind: none | fsr (a force-sensing resistor under each foot, read by
# two ADS1115/ADS1015 ADCs: force in N and contact) | switch (foot switches on an
# MCP23017 expander: contact only). Absent = none. Calibration (per-foot zero and
# threshold): `hexapod calibrate feet`, saved in calibration_file. VERIFY ON ROBOT:
# addresses, channel map, FSR constants.
foot_sensors:
  kind: none
  i2c_bus: 1                  # the IMU's bus (header pins 3/5)
  stale_s: 0.05               # a foot sample older than this is a fault, never a contact
  # feet:                     # default for fsr: RF RM RR on ADC 0 AIN0-2, LR LM LF on ADC 1
  #   - {chip: 0, channel: 0} # switch default: NO pin = GPA0-5, NC pin (nc_channel) = GPB0-5
  fsr:
    chip: ads1115             # ads1115 (16 bit, 8-860 SPS) | ads1015 (12 bit, 128-3300 SPS)
    addresses: [0x48, 0x49]   # ADDR pin to GND / VDD
    data_rate_sps: 860
    full_scale_v: 4.096       # PGA range
    sampler: background       # background: a thread cycles the inputs, the tick reads memory
    supply_v: 3.3
    divider_ohm: 10000        # ADC input to GND
    bleed_ohm: 470000         # across each FSR: unloaded feet read ~0.07 V, an open wire 0 V
    k_ohm: 10000              # FSR: R = k_ohm * F^-exponent (F in N), open below dead_band_n
    exponent: 0.9
    dead_band_n: 0.2
    threshold_n: 1.0          # contact threshold until calibrated
    hysteresis: 0.3           # contact ends below threshold * (1 - hysteresis)
  switch:
    address: 0x20             # MCP23017, A2..A0 to GND
    active_low: true          # switch closes to GND, the expander's pull-ups on
    debounce_reads: 2         # equal reads in a row (one read per tick)
