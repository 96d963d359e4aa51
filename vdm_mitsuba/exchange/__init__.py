"""File formats, apart from the geometry they carry (trimesh's exchange/):

    atomic        output paths checked before a run, files replaced whole (retry: where Windows refuses)
    images        VDM EXRs and PNG images
    ply, obj      sculpts as artists export them, every fault one line (meshes reads them)
    meshes        meshes read and written: PLY, OBJ, GLB
    export        a brush as Blender's, 3D-Coat's or ZBrush's VDM brushes read it
"""
