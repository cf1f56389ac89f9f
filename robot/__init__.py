"""The robot: control loop, safety, telemetry, configuration and the soccerbot command line."""
