# The known warehouse map of graphs/warehouse_sim.yaml (ROS map_server format).
# Drawn by scripts/make-warehouse-map: 30 m x 20 m, 0.1 m cells, racks, pillars and pallets.
image: warehouse.pgm
resolution: 0.1          # m per cell
origin: [0.0, 0.0, 0.0]  # world (x, z, yaw) of the lower-left cell
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
