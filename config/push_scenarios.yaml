# Push scenarios, replayed by push_player. Regenerate the shipped bags after editing:
#   balance-make-bags --config config/push_scenarios.yaml --output-dir bags
# Each scenario becomes bags/<name>/: /push/request WrenchStamped messages stamped in seconds
# from the scenario start: a start request with the push wrench, an end request with a zero
# wrench, and a last zero request when the recovery time is over.
#
# A push: kind impulse (size in N·s, lasting 0.1 s) or constant (size in N, lasting `duration` s);
# height in m above the sole, or `head` (the push frame's upright height, 1.4918 m); direction in
# rad (0 forward +x, clockwise seen from above positive) or forward/backward/left/right; start in s.
# Pushes must not overlap; one starting exactly when the previous ends replaces it at once.
# `recovery`: seconds after the last push ends before the scenario ends.
# One scenario file per model (this one: the sagittal model; config/push_scenarios_lateral.yaml);
# `demo` names the scenario `make demo` replays for the model.
model: models/sagittal.yaml       # the model file, relative to this file
demo: mixed_sequence

scenarios:
  impulse_series:
    description: >
      Paper Fig. 3: impulsive pushes at the head of 2.5, 5, 8, 10 and 11 N·s forward,
      each followed by 4.4 s to recover.
    pushes:
      - {kind: impulse, size: 2.5, height: head, direction: forward, start: 0.5}
      - {kind: impulse, size: 5.0, height: head, direction: forward, start: 5.0}
      - {kind: impulse, size: 8.0, height: head, direction: forward, start: 9.5}
      - {kind: impulse, size: 10.0, height: head, direction: forward, start: 14.0}
      - {kind: impulse, size: 11.0, height: head, direction: forward, start: 18.5}
    recovery: 4.0

  constant_series:
    description: >
      Like paper Fig. 4: constant pushes at the head, each held 4 s, then released with 4 s to
      recover. The paper's series is 10, 20, 30, 35 and 40 N; the node suite (estimator in the
      loop) recovers head constant pushes up to 31.5 N (35 N topples it, and 40 N is past even
      the push-known-at-once controller's physical limit, 39 N), so this series stops at 30 N:
      6, 10, 15, 20, 25, 30 N (6 N rather than 5 N: the estimator's onset threshold is 5 N).
      benchmarks/recovery.py reports the limits.
    pushes:
      - {kind: constant, size: 6.0, height: head, direction: forward, start: 0.5, duration: 4.0}
      - {kind: constant, size: 10.0, height: head, direction: forward, start: 8.5, duration: 4.0}
      - {kind: constant, size: 15.0, height: head, direction: forward, start: 16.5, duration: 4.0}
      - {kind: constant, size: 20.0, height: head, direction: forward, start: 24.5, duration: 4.0}
      - {kind: constant, size: 25.0, height: head, direction: forward, start: 32.5, duration: 4.0}
      - {kind: constant, size: 30.0, height: head, direction: forward, start: 40.5, duration: 4.0}
    recovery: 4.0
  mixed_sequence:
    description: >
      Like paper Fig. 5: an 8.5 s sequence of impulsive and constant pushes of changing size
      and height (legs 0.5 m, torso 1.1 m, head), forward and backward, each followed by
      0.6-1 s before the next, then 4 s to recover. Sizes stay well inside what the shipped
      tables recover (head impulses 11 N·s, head constant 30 N, torso constant 45 N, legs 60 N).
    pushes:
      - {kind: impulse, size: 5.0, height: head, direction: forward, start: 0.5}
      - {kind: constant, size: 20.0, height: 1.1, direction: backward, start: 1.5, duration: 1.5}
      - {kind: impulse, size: 6.0, height: 1.1, direction: forward, start: 3.8}
      - {kind: constant, size: 30.0, height: 0.5, direction: forward, start: 4.6, duration: 1.2}
      - {kind: constant, size: 15.0, height: head, direction: backward, start: 6.5, duration: 1.0}
      - {kind: impulse, size: 4.0, height: head, direction: backward, start: 8.4}
    recovery: 4.0
