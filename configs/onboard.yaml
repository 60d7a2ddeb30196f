# Defaults of the onboard stack (docs/protocols.md §7): `ctcs controller`, `ctcs bridge go2|nero`,
# `ctcs up`. Units are in the key names. Loaded by python/ctcs/onboard/config.py into frozen
# dataclasses; each value lives here once (command-line flags override a few of them).
schema: ctcs.onboard/1

robot_id: go2-1                    # the <robot> chunk of the ctcs/<robot>/... keys

zenoh:
  # The stack's meeting point: the twin (or, on the robot, the Go2's zenoh–DDS bridge)
  # listens here; the bridges, the controller and remote clients connect to it. Every
  # process also listens on an ephemeral loopback port so that zenoh's gossip links the
  # peers directly (a peer does not route for others).
  endpoint: tcp/127.0.0.1:7447
  peer_listen_endpoint: tcp/127.0.0.1:0

can:                               # the NERO bus
  interface: udp_multicast         # the robot: socketcan (can0, 1 Mbit/s set by `ip link`)
  channel: 239.74.163.2
  udp_port: 43113

bridge:
  go2:
    stale_after_s: 0.050           # no accepted rt/lowstate for this long -> damping (SPEC §8)
    damping_kd_Nms_per_rad: 3.0    # velocity gain of the damping command
    command_timeout_s: 0.050       # controller silence that also sends damping
    tick_period_s: 0.005           # watchdog tick
    status_period_s: 0.1           # ctcs/<robot>/bridge/go2/status
  nero:
    stale_after_s: 0.050           # no joint feedback for this long -> stale action (SPEC §8)
    on_stale: estop                # estop (0x150 stop) | disable (0x471) | hold
    stop_resend_period_s: 0.1      # repeat of the stop frame while tripped
    speed_percent: 50              # 0x151 speed in position-speed mode
    tick_period_s: 0.002           # longest CAN read wait / watchdog tick
    state_period_s: 0.005          # ctcs/<robot>/nero/state (200 Hz, the feedback rate)
    status_period_s: 0.1           # ctcs/<robot>/bridge/nero/status

controller:
  status_period_s: 0.05            # ctcs/<robot>/status at 20 Hz (>= 10 Hz required)
  # The bridges enforce SPEC §8's 50 ms on the robot links; this limit is the controller's own
  # check of the relay (a dead bridge); 50 ms here trips spuriously on a loaded 2-core host.
  state_timeout_s: 0.25            # relayed state older than this -> controller watchdog (latched)
  arm_command_period_s: 0.005      # NERO joint targets at 200 Hz (the legs get every 2 ms tick)
  startup_timeout_s: 60.0          # wait this long for the first state before giving up
  place_timeout_s: 1.0             # twin only: wait for a placement to show in the joints
  place_tolerance_rad: 0.02        # joints within this of the selected stance = placed
  # On the robot (no --twin) the controller does not walk to a selected stance: a task is refused
  # (`approach_required`, the previous task stays) unless the robot already stands there within
  # these (null: not checked; docs/protocols.md §7).
  approach_offset_max_m: 0.10      # largest horizontal distance of a foot or the base from its place in the selected stance
  approach_support_gap_max_m: 0.03 # distance of the plate's contact point from the selected surface's plane
  stance_force_min_N: 10.0         # foot_force above this = foot in stance (leg odometry)
  # The support plane the controller holds the plate on: observed (the plate keeps the normal
  # distance the leg odometry sees it at, its normal force is force-controlled) | scene (the
  # plate is driven onto the scene's plane: only with a drift-free base position, e.g. mocap).
  support_plane: observed
  # The arm state the controller plans and tracks from: commanded (the NERO is a stiff position
  # servo that holds what it was sent; replanning from its measured, load-deflected joints made
  # every 10 Hz plan restart the arm from where it sagged, up to 0.15 rad off) | measured.
  arm_state: commanded
  selection:
    method: ctcs
    candidates_per_surface: 40     # modest, so a reselection takes seconds (configs/ctcs.yaml: 5000)
    seed: 0
    timeout_s: 120.0               # a selection taking longer is abandoned (error reply)
    # The selection worker process runs at this niceness: a selection is seconds of work on
    # every core, and the control loop, the bridges (and the twin) must keep their rates.
    nice: 10
  apply_timeout_s: 5.0             # a new reference must reach the control loop within this
  remote_queue_size: 8             # pending select/task requests before `busy`

up:
  stop_timeout_s: 10.0             # SIGTERM -> SIGKILL grace per child
  # --twin: the twin's Go2 firmware watchdog [s] (`ctcs twin --go2-lost-command-s`); null keeps
  # the firmware model's 50 ms. A host too small for the stack (2 cores: four processes at
  # 500 Hz) stalls the command stream past 50 ms now and then: each trip damps the legs for the
  # rest of the gap and a leaning stance sinks (docs/twin.md).
  twin_go2_lost_command_s: null
  # --twin: "commands" makes each of the twin's physics steps wait for a fresh LowCmd_ (never
  # faster than real time), so a starved controller slows the simulated clock instead of leaving
  # the physics uncommanded; "wall": the wall clock alone, as the robot (`ctcs twin --pace`).
  twin_pace: commands
