"""File formats: parsing and checking into plain data (no Blender)."""
