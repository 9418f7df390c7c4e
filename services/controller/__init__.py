"""Central controller service: schedule, reactive, MPC-NS, MPC-SA behind one plug-in interface."""
