"""Simulation and environments: MuJoCo Warp worlds of the Go2 and the tasks built on them."""
