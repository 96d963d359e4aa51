"""The Blender extension: extension builds the zip of the add-on in addon/ (its brushes are made
by vdm_mitsuba.assets, which the zip carries)."""
