"""Buses and nodes: bus specs, the in-process hub, the node runner, transmit safety, bus load."""
