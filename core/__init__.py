"""Head Take's maths and file formats. Nothing in this package imports bpy."""
