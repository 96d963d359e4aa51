"""Brushes as Blender assets, made by real Blender: asset libraries and brush scripts (library,
which drives Blender) and the brush settings as Blender holds them (in_blender, which runs inside
Blender; the add-on carries it as blender_assets.py)."""
