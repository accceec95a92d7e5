# Push scenarios of the 3-D model, replayed by push_player (`make demo DEMO_ARGS="--model 3d --lqr"`).
# Regenerate the shipped bags after editing:
#   balance-make-bags --config config/push_scenarios_3d.yaml --output-dir bags
# Same format as config/push_scenarios.yaml. Directions in rad (0 forward +x, clockwise seen from
# above positive: pi/2 pushes to the right, -y) or forward/backward/left/right; `head` is the 3-D
# head, 1.3107 m (the stance, knees bent). Bag names start with 3d_ (bags/ is shared by the models).
model: models/3d.yaml
demo: 3d_mixed_sequence

scenarios:
  3d_mixed_sequence:
    description: >
      Like paper Fig. 5, from several directions: a 6 s sequence of impulsive and constant pushes
      at the torso (1.0 m) and the head, forward, to the left, backward-right, backward and
      forward-left, each followed by 0.6-1 s before the next, then 2.5 s to recover. Sizes stay
      well within what the upright LQR recovers in every direction (README, the 3-D model: 5.75 N s
      and 12 N sideways at the least), so that the bag runs on the upright LQR as well as on the
      optimised tables.
    pushes:
      - {kind: impulse, size: 3.0, height: head, direction: forward, start: 0.5}
      - {kind: constant, size: 8.0, height: 1.0, direction: left, start: 1.3, duration: 1.0}
      - {kind: impulse, size: 3.0, height: head, direction: 2.356194490192345, start: 3.0}
      - {kind: constant, size: 8.0, height: head, direction: backward, start: 3.8, duration: 1.0}
      - {kind: impulse, size: 3.0, height: 1.0, direction: -0.7853981633974483, start: 5.5}
    recovery: 2.5
