# Service-robot domain, robust variant (docs/service_robot.md, "Sensing misses"): the
# paper's floor plan and robot (config/service_robot.yaml, which Table I and Fig. 3 keep)
# with looks that miss a present human, a battery reserve and the idle drain charged while
# charging.  `rsr demo` runs this game (domain service_robot_robust, its own bundle).
# Units: metres, seconds, battery in percent of capacity.  Frame: `map`, x right, y up.
domain: service_robot

floorplan:
  size: [12.0, 6.0]              # apartment outline, x by y
  wall_thickness: 0.1
  wall_height: 0.5
  corridor: {x: [3.0, 12.0], y: [2.5, 3.5]}
  # Rooms: axis-aligned rectangles.  `look` is the search pose the robot drives to
  # inside the room; `door` is the door centre on the room's wall to the corridor.
  rooms:
    R1: {x: [0.0, 3.0],  y: [0.0, 6.0], door: [3.0, 3.0],  look: [1.0, 3.0]}
    R2: {x: [3.0, 5.0],  y: [3.5, 6.0], door: [4.0, 3.5],  look: [4.0, 4.8]}
    R3: {x: [5.0, 7.5],  y: [3.5, 6.0], door: [6.25, 3.5], look: [6.25, 4.8]}
    R4: {x: [7.5, 10.0], y: [3.5, 6.0], door: [8.0, 3.5],  look: [9.4, 5.4]}
    R5: {x: [10.0, 12.0], y: [3.5, 6.0], door: [11.0, 3.5], look: [11.0, 4.8]}
    R6: {x: [3.0, 5.5],  y: [0.0, 2.5], door: [4.25, 2.5], look: [4.25, 1.2]}
    R7: {x: [5.5, 8.0],  y: [0.0, 2.5], door: [6.75, 2.5], look: [6.75, 1.2]}
    R8: {x: [8.0, 12.0], y: [0.0, 2.5], door: [8.5, 2.5],  look: [11.4, 0.5]}
  door_width: 0.9
  # The charging dock sits in the corridor, near R7/R8.
  dock: [7.0, 3.0]

robot:
  urdf: turtlebot.urdf           # relative to config/
  wheel_radius: 0.033
  wheel_separation: 0.160
  max_speed: 0.22                # m/s, TurtleBot3 Burger
  nav_speed: 0.20                # m/s the travel times are computed with
  radius: 0.105

battery:
  capacity: 100.0                # percent
  drain_per_metre: 7.0           # percent per metre driven
  drain_per_second: 0.02         # percent per second, idle electronics
  charge_per_second: 4.0         # percent per second while docked
  resolution: 1.0                # percent per battery level of the game abstraction
  charge_step: 2.0               # seconds per charging action of the game
  reserve: 5.0                   # percent: the game's empty level (G battery > reserve)
  idle_drain: 0.02               # percent per second the electronics draw while charging

human:
  candidate_rooms: [R1, R4, R8]  # the human is only ever in one of these
  # where the human stands in each candidate room (visible from the room's look pose)
  spots: {R1: [0.6, 1.2], R4: [9.0, 5.6], R8: [11.6, 1.4]}

# The look model: P(a look misses a present human), and the environment assumption that
# a room holding the human is missed at most max_misses times per round.
sensing:
  missed_detection: 0.2
  max_misses: 2

# Candidate instantiations p_i of the runtime information (paper §V-A, Fig. 3),
# probabilities of the human being in [R1, R4, R8].
candidates:
  - [0.7, 0.1, 0.2]
  - [0.1, 0.7, 0.2]
  - [0.2, 0.1, 0.7]
