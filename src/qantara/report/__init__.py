"""Looking at a checkpoint: decoded rollouts, the noise square, the run report page."""
