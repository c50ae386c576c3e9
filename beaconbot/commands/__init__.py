"""The `beaconbot` command line's sub-commands (`beaconbot.cli` lists them): each module
has `add_parser(subparsers)`, which declares its arguments, and `run(args) -> int`, which
does the work with the package's parts and prints or writes what the user asked for. The
top layer: it may import anything below; nothing in the package imports it.
"""
