"""rgbddog: dog pose and shape from depth images."""
__version__ = "0.1.0"
