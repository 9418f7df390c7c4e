"""Weather service: the plant's outdoor temperature every 30 s and the controller's forecast."""
