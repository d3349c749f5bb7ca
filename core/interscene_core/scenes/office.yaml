# Office, 7 m x 6 m. World frame: origin at the room centre, +z up, metres, yaw in degrees.
name: office
description: >
  An office with two desks (their chairs turned away from them), a meeting table,
  a sofa, two stools, a filing cabinet and a bookshelf.
room:
  size_x: 7.0
  size_y: 6.0
  walls: {height: 2.6, thickness: 0.12}
objects:
  - name: chair_1
    category: chair
    asset: primitive
    dimensions: {seat_height: 0.47, backrest_height: 0.55}
    pose: {x: -2.0, y: 1.4, yaw_deg: -90}
  - name: chair_2
    category: chair
    asset: primitive
    dimensions: {seat_height: 0.47, backrest_height: 0.55}
    pose: {x: 2.0, y: 1.4, yaw_deg: -100}
  - name: chair_3
    category: chair
    asset: primitive
    dimensions: {seat_height: 0.44, seat_width: 0.45, seat_depth: 0.44}
    pose: {x: 0.8, y: -2.4, yaw_deg: 90}
  - name: sofa_1
    category: sofa
    asset: primitive
    dimensions: {width: 2.0, depth: 0.9}
    pose: {x: -3.0, y: -0.8, yaw_deg: 0}
  - name: stool_1
    category: stool
    asset: primitive
    pose: {x: 0.0, y: 0.4, yaw_deg: 0}
  - name: stool_2
    category: stool
    asset: primitive
    dimensions: {seat_height: 0.65, seat_width: 0.35, seat_depth: 0.35}
    pose: {x: 2.8, y: -2.3, yaw_deg: 180}
  - name: desk_1
    category: table
    asset: primitive
    dimensions: {height: 0.75, width: 1.6, depth: 0.8}
    pose: {x: -2.0, y: 2.4, yaw_deg: 90}
  - name: desk_2
    category: table
    asset: primitive
    dimensions: {height: 0.75, width: 1.6, depth: 0.8}
    pose: {x: 2.0, y: 2.4, yaw_deg: 90}
  - name: meeting_table
    category: table
    asset: primitive
    dimensions: {height: 0.75, width: 0.9, depth: 0.9}
    pose: {x: -0.8, y: -1.8, yaw_deg: 0}
  - name: filing_cabinet
    category: box
    asset: primitive
    dimensions: {size_x: 0.5, size_y: 0.6, height: 1.2}
    pose: {x: 3.2, y: 0.0, yaw_deg: 0}
  - name: bookshelf
    category: box
    asset: primitive
    dimensions: {size_x: 1.2, size_y: 0.4, height: 1.8}
    pose: {x: 0.0, y: 2.75, yaw_deg: 0}
character: {x: 0.6, y: -0.8, yaw_deg: 90}
plans:
  plan_0: [sit chair_1, getup chair_1, sit chair_2, getup chair_2, sit sofa_1]
  plan_1: [sit stool_1, getup stool_1, sit chair_3, getup chair_3, lie sofa_1]
  plan_2: [sit stool_2, getup stool_2, walk_to 0.0 -0.6, sit chair_1, getup chair_1, sit stool_1]
