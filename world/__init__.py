"""The world: the only process that knows true poses."""
