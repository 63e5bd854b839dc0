"""uav_sim."""
