"""Control: the law and its clip, safety, gain tables, scheduling, the offline closed loop."""
