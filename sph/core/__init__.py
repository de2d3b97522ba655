"""The core layer: the scene schema and its validation, the particle State, the method registry,
the engine protocol and the time-step bounds. It imports no other layer."""
