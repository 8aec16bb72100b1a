"""The stowing executive: cell configs, the run, the CLI and the robot backends."""
