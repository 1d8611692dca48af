# The default picking runtime config (strawpick.runtime.picking_config.PickingConfig).
# SI units: metres, seconds, radians. The paper's values (Section 2.3), converted from mm.
method: hybrid            # direct | look_once | hybrid | hybrid_plus
selection: fewest_obstacles   # fewest_obstacles | lowest
home: [0.0, 1.2, 0.05]    # joints: theta1 [rad], theta2 [rad], z [m]
log_path: null            # a JSONL file every pick appends its log to
target_class: ripe        # the detector's class picked (by name, from the model's metadata)
obstacle_classes: [unripe]  # its other classes: avoided, never picked
gripper:
  r_gri: 0.0175           # clear opening radius (35 mm aperture at the inner surfaces)
planner:
  delta: 0.008            # risk circle r_risk = r_gri + delta
  h_bot: 0.08             # bottom layer height
  h_top: 0.04             # top layer height
  bottom_radius_factor: 2.0
  central_radius_factor: 2.0
  top_radius_factor: 3.0
  offset_push: 0.001      # P0, P1 below the target's box bottom
  low_offset: 0.03        # P1,l below P1
  group_threshold: 0.010  # Eq. 1
  step_z: 0.015           # Eq. 2
  k_central: 1.0          # Eq. 5: drag capped at k r_gri
  k_top: 2.0
  zigzag_segments: 4      # look_once only
  obstacle_extent: null   # null: the method decides (true for hybrid_plus); see docs/planner.md
control:
  p0_threshold: 0.010
  p1_threshold: 0.005
  gain: 3.0
  dt: 0.02
  servo_timeout: 8.0
  move_timeout: 15.0
  stall_time: 1.0         # a move whose tip advances less than stall_distance in stall_time
  stall_distance: 0.001   # is blocked (stages 2-3: the arm's working space ends there)
  speed_scale: 0.5
  max_rounds_stage2: 5
  max_rounds_stage3: 12
  detach_down: 0.03
  approach_below: 0.08
  gripper_timeout: 3.0
  waypoint_threshold: 0.002   # hybrid_plus: the drag target B
  waypoint_timeout: 2.0
  max_repush: 2
  repush_drop: 0.02
  predict_window: 6
  predict_horizon: 0.12
  predict_max_shift: 0.03
  visual_loop: true       # hybrid_plus: every stage follows the predicted target; false scored
                          # higher on cluster-large (docs/planner.md, "Closed visual loop, measured")
  loop_max_shift: 0.008   # and from stage 2 on, the prediction's cap (the target is in the ring)
recovery:                 # hybrid_plus only; see docs/planner.md, "Recoveries"
  pushed_up: true         # stage 3: not past the cutter after the expected rise -> lower, retry
  captured: true          # before the cut: another berry in the gripper -> release, retry
  pushed_up_tries: 2
  captured_tries: 2
  max_time: 12.0          # s, all recoveries of one pick
  pushed_up_travel: 0.06  # rise above the target's top by which the berry must pass the cutter
  pushed_up_drop: 0.02    # lower the tip this far under the target's bottom
  ring_margin: 0.005      # a target seen beyond r_gri + this is outside the ring
  settle_s: 0.5
  drag_gain: 1.0          # each recovery: k_central, k_top + this
  delta_gain: 0.005       # each recovery: delta + this
scara:
  l1: 0.25
  l2: 0.20
  theta1_limits: [-2.6, 2.6]
  theta2_limits: [-2.6, 2.6]
  z_limits: [0.0, 0.45]
  max_speed: [1.5, 2.0, 0.15]
  max_accel: [6.0, 8.0, 1.0]
