"""The one run envelope every command and the Python API go through."""
