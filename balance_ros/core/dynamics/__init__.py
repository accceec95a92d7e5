"""Physics: rigid-body and contact dynamics, their CasADi transcription, the simulator engine."""
