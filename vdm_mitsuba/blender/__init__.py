"""Brushes in Blender: the brush settings and asset libraries as Blender makes them (assets, which
runs inside Blender; library, which drives it), and the Blender extension (extension builds the
zip of the add-on in addon/)."""
