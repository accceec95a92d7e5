"""Push estimation from joint states and foot wrenches."""
