"""Robot side: the controller (pure, no zenoh) and the agent process that feeds it."""

from swarmsplit.bus_schema._build import refuse_stale

# compiled by mypyc (setup.py): never older than their sources
refuse_stale(__path__[0], ("control_math", "perception", "pairing", "controller"))
