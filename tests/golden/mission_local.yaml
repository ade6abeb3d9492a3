# The paper's hover point (z0 = -100 m = 100 m altitude) and a square, NED metres: the same
# mission as mission_local.csv.
items:
  - {seq: 0, command: TAKEOFF, x_m: 0, y_m: 0, z_m: -100, hold_s: 0, acceptance_radius_m: 0}
  - {seq: 1, command: WAYPOINT, x_m: 10, y_m: 0, z_m: -100, yaw_deg: 0, hold_s: 2,
     acceptance_radius_m: 0.5}
  - seq: 2
    command: WAYPOINT
    x_m: 10
    y_m: 10
    z_m: -100
    yaw_deg: 90
    hold_s: 2
    acceptance_radius_m: 0.5
  - {seq: 3, command: waypoint, x_m: 0, y_m: 10, z_m: -100, yaw_deg: 180, hold_s: 0,
     acceptance_radius_m: 0.5}
  - {seq: 4, command: NAV_WAYPOINT, x_m: 0, y_m: 0, z_m: -100, yaw_deg: .nan, hold_s: 0,
     acceptance_radius_m: 0.5}
  - {seq: 5, command: LAND, x_m: 0, y_m: 0, z_m: 0, yaw_deg: null}
