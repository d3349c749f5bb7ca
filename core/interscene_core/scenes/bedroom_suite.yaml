# Bedroom suite, 8 m x 7 m. World frame: origin at the room centre, +z up, metres, yaw in degrees.
name: bedroom_suite
description: >
  A bedroom with a double bed, a sofa, a desk with its chair, an armchair, two stools,
  a nightstand, a wardrobe and a low table.
room:
  size_x: 8.0
  size_y: 7.0
  walls: {height: 2.5, thickness: 0.1}
objects:
  - name: bed_1
    category: bed
    asset: primitive
    dimensions: {length: 2.0, width: 1.6, mattress_height: 0.50, headboard_height: 0.6}
    pose: {x: -1.5, y: 2.45, yaw_deg: -90}
  - name: sofa_1
    category: sofa
    asset: primitive
    dimensions: {width: 1.8, depth: 0.9}
    pose: {x: 3.5, y: -1.0, yaw_deg: 180}
  - name: chair_1
    category: chair
    asset: primitive
    pose: {x: 2.5, y: 2.2, yaw_deg: -90}
  - name: chair_2
    category: chair
    asset: primitive
    dimensions: {seat_height: 0.42, seat_width: 0.60, seat_depth: 0.60, backrest_height: 0.40}
    pose: {x: -1.0, y: -2.8, yaw_deg: 90}
  - name: stool_1
    category: stool
    asset: primitive
    pose: {x: -3.5, y: -0.5, yaw_deg: 0}
  - name: stool_2
    category: stool
    asset: primitive
    dimensions: {seat_height: 0.35}
    pose: {x: 1.2, y: -2.9, yaw_deg: 70}
  - name: desk
    category: table
    asset: primitive
    dimensions: {height: 0.75, width: 1.2, depth: 0.6}
    pose: {x: 2.5, y: 3.1, yaw_deg: 90}
  - name: nightstand
    category: box
    asset: primitive
    dimensions: {size_x: 0.45, size_y: 0.45, height: 0.55}
    pose: {x: -0.2, y: 3.1, yaw_deg: 0}
  - name: wardrobe
    category: box
    asset: primitive
    dimensions: {size_x: 0.6, size_y: 1.8, height: 2.0}
    pose: {x: -3.65, y: 2.0, yaw_deg: 0}
  - name: low_table
    category: table
    asset: primitive
    dimensions: {height: 0.45, width: 0.9, depth: 0.5}
    pose: {x: 1.5, y: -0.5, yaw_deg: 0}
character: {x: 0.0, y: 0.5, yaw_deg: 180}
plans:
  plan_0: [sit chair_1, getup chair_1, sit sofa_1, getup sofa_1, lie bed_1]
  plan_1: [lie sofa_1, getup sofa_1, sit chair_2, getup chair_2, lie bed_1]
  plan_2: [sit stool_1, getup stool_1, sit bed_1, getup bed_1, sit stool_2]
