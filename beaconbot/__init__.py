"""beaconbot."""
