"""The wire: byte transports, the MAVLink 2 codec and its typed messages, signing, endpoints,
telemetry logs, link faults."""
