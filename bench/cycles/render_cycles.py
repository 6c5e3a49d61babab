# Run by Blender (blender -b --factory-startup --python render_cycles.py -- GLB CAMERA SPP THREADS OUT.json):
# imports a `mastsim scene export`, sets Cycles up as close to mastsim's renderer as it goes
# (docs/render.md, "Against Blender Cycles"), renders through CAMERA twice and writes the times.
import json
import os
import struct
import sys
import time

import numpy

# Debian 12's Blender 3.4 importer still uses numpy.bool, which numpy 1.24 removed.
if not hasattr(numpy, "bool"):
    numpy.bool = numpy.bool_

import bpy  # noqa: E402

glb, camera, spp, threads, out = sys.argv[sys.argv.index("--") + 1:][:5]
spp, threads = int(spp), int(threads)

with open(glb, "rb") as f:
    data = f.read()
doc = json.loads(data[20:20 + struct.unpack("<I", data[12:16])[0]])
extras = doc["scenes"][0]["extras"]["mastsim"]
cam_extras = next(c["extras"]["mastsim"] for c in doc["cameras"] if c["extras"]["mastsim"]["camera"] == camera)

bpy.ops.wm.read_factory_settings(use_empty=True)
t0 = time.perf_counter()
bpy.ops.import_scene.gltf(filepath=glb)
import_s = time.perf_counter() - t0

scene = bpy.context.scene
cam = bpy.data.objects[f"{camera} (pinhole approximation)"]
scene.camera = cam
w, h = cam_extras["width"], cam_extras["height"]
scene.render.resolution_x, scene.render.resolution_y = w, h
scene.render.resolution_percentage = 100
# The principal point: Blender shifts the image window in units of its larger side.
cam.data.sensor_fit = "HORIZONTAL"
cam.data.sensor_width = 36.0
cam.data.lens = cam_extras["fx"] * 36.0 / w
cam.data.shift_x = ((w - 1) / 2 - cam_extras["cx"]) / max(w, h)
cam.data.shift_y = (cam_extras["cy"] - (h - 1) / 2) / max(w, h)
scene.render.pixel_aspect_x, scene.render.pixel_aspect_y = 1.0, cam_extras["fx"] / cam_extras["fy"]

# mastsim's light: a sun with hard shadows and a uniform sky; direct light only.
light = extras["lighting"]
for o in bpy.data.objects:
    if o.type == "LIGHT":
        o.data.angle = 0.0
world = bpy.data.worlds.new("sky")
world.use_nodes = True
world.node_tree.nodes["Background"].inputs["Color"].default_value = (1, 1, 1, 1)
world.node_tree.nodes["Background"].inputs["Strength"].default_value = light["sky_ambient"]
scene.world = world

scene.render.engine = "CYCLES"
c = scene.cycles
c.device = "CPU"
c.samples = spp
c.use_adaptive_sampling = False
c.use_denoising = False
c.max_bounces = 0
c.diffuse_bounces = c.glossy_bounces = c.transmission_bounces = c.volume_bounces = c.transparent_max_bounces = 0
c.pixel_filter_type = "BOX"
c.filter_width = 1.0
c.seed = 1
scene.render.threads_mode = "FIXED"
scene.render.threads = threads
scene.render.use_persistent_data = True  # the second render reuses the BVH: the sampling alone
scene.view_settings.view_transform = "Standard"
scene.render.image_settings.file_format = "PNG"
scene.render.image_settings.color_mode = "BW"

times = []
for k in range(2):
    scene.render.filepath = os.path.splitext(out)[0] + ".png"
    t0 = time.perf_counter()
    bpy.ops.render.render(write_still=(k == 1))
    times.append(time.perf_counter() - t0)

with open(out, "w") as f:
    json.dump({"version": bpy.app.version_string, "import_s": import_s, "first_render_s": times[0],
               "second_render_s": times[1], "width": w, "height": h, "samples": spp, "threads": threads,
               "settings": {"device": "CPU", "max_bounces": 0, "adaptive_sampling": False, "denoising": False,
                            "pixel_filter": "box 1 px", "sun_angle": 0.0, "world": "uniform, sky_ambient",
                            "persistent_data": True}}, f)
