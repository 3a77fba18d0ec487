# The extension's entry point (it loads as bl_ext.<repo>.handshape); the add-on itself is
# the handshape_addon package beside this file.
from .handshape_addon import register, unregister

__all__ = ["register", "unregister"]
