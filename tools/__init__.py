"""The swarmsplit command line and its tools."""
