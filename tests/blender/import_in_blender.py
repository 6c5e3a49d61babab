# Run by Blender (blender -b --factory-startup --python import_in_blender.py -- GLB OUT.json):
# imports a mastsim scene export with Blender's own glTF importer, renders a small Cycles image
# through one of its cameras, and writes what Blender made of it as JSON for
# blender_import_test.py to check.
import json
import sys

import numpy

# Debian 12's Blender 3.4 importer still uses numpy.bool, which numpy 1.24 removed.
if not hasattr(numpy, "bool"):
    numpy.bool = numpy.bool_

import bpy  # noqa: E402

glb, out = sys.argv[sys.argv.index("--") + 1:][:2]
bpy.ops.wm.read_factory_settings(use_empty=True)
result = bpy.ops.import_scene.gltf(filepath=glb)
objects = {}
for o in bpy.data.objects:
    entry = {"type": o.type, "location": list(o.matrix_world.translation),
             "forward": list(o.matrix_world.to_3x3() @ __import__("mathutils").Vector((0, 0, -1)))}
    if o.type == "MESH":
        entry["vertices"] = len(o.data.vertices)
        entry["polygons"] = len(o.data.polygons)
        entry["materials"] = [m.name for m in o.data.materials if m]
    if o.type == "CAMERA":
        entry["angle_y"] = o.data.angle_y
        entry["angle_x"] = o.data.angle_x
    objects[o.name] = entry

scene = bpy.context.scene
cams = sorted(n for n, e in objects.items() if e["type"] == "CAMERA" and n.startswith("navcam_left"))
render = {}
if cams:
    scene.camera = bpy.data.objects[cams[0]]
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = 4
    scene.cycles.use_denoising = False
    scene.render.resolution_x, scene.render.resolution_y = 64, 48
    scene.render.resolution_percentage = 100
    scene.render.filepath = out + ".png"
    bpy.ops.render.render(write_still=True)
    img = bpy.data.images.load(out + ".png")
    px = numpy.array(img.pixels[:]).reshape(-1, 4)
    render = {"camera": cams[0], "mean": float(px[:, :3].mean()), "max": float(px[:, :3].max())}

with open(out, "w") as f:
    json.dump({"import": list(result), "objects": objects, "render": render,
               "version": bpy.app.version_string}, f)
