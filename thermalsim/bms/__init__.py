"""Driving a real building over BACnet/IP: the point map, the safety rules of every write, the
BACnet link (bacpypes3) and a virtual BACnet building for tests and demos (docs/bms.md)."""
