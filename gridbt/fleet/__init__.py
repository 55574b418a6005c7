"""gridbt as a VDA 5050 vehicle: MQTT topics and connection, the 2.x and 3.0 messages,
order validation and stitching against the grid, the vehicle loop (`gridbt agv`)."""
