"""What the processes need besides the contract: typed TOML configuration, joining the zenoh bus, and the
credentials and access control that let a robot speak only for itself.

`typed_toml` is pure Python (the controller's presets use it); `zenoh_session` and `security` are for the
process entries only, never for the controller.
"""
