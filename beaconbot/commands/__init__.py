"""Sub-commands of the `beaconbot` command line; each module has add_parser() and run()."""
