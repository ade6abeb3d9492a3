"""The navigator (as PX4's navigator module): the reference of each flight mode - hold, takeoff,
land, offboard, mission, return - from the mode the commander (autopilot.commander) selected.
It keeps no mode and takes no failsafe decision."""
