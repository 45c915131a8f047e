"""The Blender side of Head Take: registration, properties, and the objects a take becomes."""
