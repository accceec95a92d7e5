# Push scenarios of the lateral model, replayed by push_player (`make demo DEMO_ARGS="--model lateral"`).
# Regenerate the shipped bags after editing:
#   balance-make-bags --config config/push_scenarios_lateral.yaml --output-dir bags
# Same format as config/push_scenarios.yaml. Directions: left (+y, -pi/2) or right (-y, +pi/2);
# `head` is the lateral head, 1.314 m. Bag names start with lateral_ (bags/ is shared by the models).
model: models/lateral.yaml
demo: lateral_mixed_sequence

scenarios:
  lateral_mixed_sequence:
    description: >
      Like paper Fig. 5, sideways: a 6 s sequence of impulsive and constant pushes of changing size
      and height (pelvis 0.661 m, torso 1.0 m, head), to the left and to the right, each followed by
      0.6-1 s before the next, then 2.5 s to recover. Heights stay on the lateral tables' rows
      (0.661 m to the head) and sizes within what the node-suite chain recovers with them (the
      chain, estimator in the loop, is weaker than the tables alone: README, Results).
    pushes:
      - {kind: impulse, size: 4.0, height: head, direction: left, start: 0.5}
      - {kind: constant, size: 10.0, height: 1.0, direction: right, start: 1.3, duration: 1.0}
      - {kind: impulse, size: 3.0, height: 0.661, direction: right, start: 3.0}
      - {kind: constant, size: 10.0, height: head, direction: left, start: 3.8, duration: 1.0}
      - {kind: impulse, size: 4.0, height: 1.0, direction: left, start: 5.5}
    recovery: 2.5
