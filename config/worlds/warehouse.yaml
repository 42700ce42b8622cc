# The warehouse of graphs/warehouse_sim.yaml as camera_sim sees it: the same map
# (config/maps/warehouse.yaml, drawn by scripts/make-warehouse-map), extruded to heights.
# Format: plugins/camera_sim/README.md. Heights in metres above the floor; regions are
# axis-aligned boxes of the world frame, and the first that holds a blocked cell's centre gives
# that cell its height and texture.
map: ../maps/warehouse.yaml
ceiling_height_m: 8.0
floor_texture: concrete
ceiling_texture: ceiling
outside_texture: wall
obstacle: {height_m: 1.1, texture: crates}     # pallets loaded with boxes
regions:
  - {name: south wall, x_m: [0, 30], z_m: [0, 0.2], height_m: 8.0, texture: wall}
  - {name: north wall, x_m: [0, 30], z_m: [19.8, 20], height_m: 8.0, texture: wall}
  - {name: west wall, x_m: [0, 0.2], z_m: [0, 20], height_m: 8.0, texture: wall}
  - {name: east wall, x_m: [29.8, 30], z_m: [0, 20], height_m: 8.0, texture: wall}
  - {name: racks, x_m: [4, 24], z_m: [3, 14.5], height_m: 3.2, texture: rack}
  - {name: pillars, x_m: [0, 30], z_m: [17.5, 18.1], height_m: 8.0, texture: papers}
  - {name: loading-bay pallet, x_m: [26, 28], z_m: [3.5, 5], height_m: 0.9, texture: books}
textures:
  concrete: {procedural: noise, size_m: 3.0, mean: 125, contrast: 55, seed: 11}
  ceiling: {procedural: noise, size_m: 6.0, mean: 170, contrast: 40, seed: 12}
  wall: {procedural: bricks, size_m: 2.0, mean: 140, contrast: 50, seed: 13}
  rack: {procedural: rack, size_m: 3.2, mean: 120, contrast: 60, seed: 14}
  crates: {image: textures/tum_keyboard.png, size_m: 0.8}
  books: {image: textures/tum_book.png, size_m: 0.6}
  papers: {image: textures/tum_papers.png, size_m: 0.6}
