"""BMS adapter service: a real (or virtual) building over BACnet/IP in the plant's place."""
