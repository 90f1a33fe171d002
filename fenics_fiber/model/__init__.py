"""What is simulated: the Reissner beam (beam), single-beam layouts (geometry) and the
compliant inclusion (inclusion). The equations are in docs/model.md."""
