"""Robot side: the controller (pure, no zenoh) and the agent process that feeds it."""
