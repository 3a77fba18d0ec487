"""Every bpy adapter of the add-on: `api` reads and writes Blender through these, the solver
never sees them. rig builds the armature, pose and keys write it, transaction makes a write
all or nothing, target and bvh turn a mesh object into a solver surface, results keep the
solver's results on the hand, primitives and preview make objects and pictures."""
