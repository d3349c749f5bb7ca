# Living room, 8 m x 6 m. World frame: origin at the room centre, +z up, metres, yaw in degrees.
name: living_room
description: >
  A living room with two sofas, two chairs and two stools around a coffee table,
  a side table and a plant box.
room:
  size_x: 8.0
  size_y: 6.0
  walls: {height: 2.5, thickness: 0.1}
objects:
  - name: sofa_1
    category: sofa
    asset: primitive
    dimensions: {width: 2.2, depth: 0.9, seat_height: 0.42}
    pose: {x: -1.2, y: 2.5, yaw_deg: -90}
  - name: sofa_2
    category: sofa
    asset: primitive
    dimensions: {width: 1.7, depth: 0.85, seat_height: 0.40, backrest_height: 0.35}
    pose: {x: 3.45, y: 0.0, yaw_deg: 180}
  - name: chair_1
    category: chair
    asset: primitive
    pose: {x: 1.6, y: 2.4, yaw_deg: -90}
  - name: chair_2
    category: chair
    asset: primitive
    dimensions: {seat_height: 0.48, seat_width: 0.50, seat_depth: 0.50, backrest_height: 0.50}
    pose: {x: -3.4, y: -0.6, yaw_deg: 0}
  - name: stool_1
    category: stool
    asset: primitive
    pose: {x: 1.0, y: -2.4, yaw_deg: 90}
  - name: stool_2
    category: stool
    asset: primitive
    dimensions: {seat_height: 0.60, seat_width: 0.36, seat_depth: 0.36}
    pose: {x: 3.3, y: -2.3, yaw_deg: 180}
  - name: coffee_table
    category: table
    asset: primitive
    dimensions: {height: 0.45, width: 1.0, depth: 0.6}
    pose: {x: -1.2, y: 0.7, yaw_deg: 90}
  - name: side_table
    category: table
    asset: primitive
    dimensions: {height: 0.75, width: 1.4, depth: 0.7}
    pose: {x: -2.5, y: -2.5, yaw_deg: 90}
  - name: plant_box
    category: box
    asset: primitive
    dimensions: {size_x: 0.5, size_y: 0.5, height: 0.8}
    pose: {x: 3.5, y: 2.5, yaw_deg: 0}
character: {x: 0.0, y: -1.0, yaw_deg: 90}
plans:
  plan_0: [sit chair_1, getup chair_1, sit sofa_1, getup sofa_1, sit stool_1]
  plan_1: [sit chair_2, getup chair_2, lie sofa_2, getup sofa_2, sit stool_2]
  plan_2: [lie sofa_1, getup sofa_1, sit stool_2, getup stool_2, walk_to -0.5 -1.5, sit chair_2]
  stand_still: [wait 10]
  # demo: `make demo` runs it: walk to the 0.6 m stool, sit, stand up, walk back to the start.
  demo: [sit stool_2, getup stool_2, walk_to 0.0 -1.0]
