"""Head Take's interface: the "Head Take" tab of the 3D viewport's sidebar."""
