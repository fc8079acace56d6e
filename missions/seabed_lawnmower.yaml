# A lawnmower survey over the seabed near the pipeline: the camera 3 m above the seabed, looking
# down from the head (pitched 60 deg by joint 1) while the body stays level along the lines.
version: 1
name: seabed lawnmower
terrain: terrain/pipeline.ply
terrain_up: ned
start: {position_ned_m: [-20.0, -5.0, 16.5]}
seed: 1
segments:
  - type: lawnmower
    polygon_ne_m: [[-20.0, -5.0], [20.0, -5.0], [20.0, 10.0], [-20.0, 10.0]]
    altitude_m: 3.0
    overlap: 0.2
    speed_m_s: 0.3
