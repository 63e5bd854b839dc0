"""ue_sim."""
