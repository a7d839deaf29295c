"""sim_hal."""
