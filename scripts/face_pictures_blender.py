# Blender side of scripts/face_pictures (run by it, not by hand):
#   blender -b --factory-startup --python scripts/face_pictures_blender.py -- \
#       --clip CLIP_DIR [--size PX] [--samples N] OUT.png=IN.glb [OUT.png=IN.glb ...]
# Imports each glb with Blender's own glTF importer and checks that the scene has what the file
# holds: one mesh with its vertices, a shape key per morph target, and an animation with a key per
# frame whose shape-key values change over the frames; exits 1 otherwise. The frame shown is the
# one where the first file's face moves most (RMS over the vertices, from its first frame); every picture
# is that frame: the clip's image beside a Cycles render (CPU) of the face, coloured by how far
# each vertex moved (grey-blue at rest, yellow, red at 10 mm, as rviz shows face_mesh).
import argparse
import json
import math
import os
import struct
import sys

import bpy
import numpy as np
from mathutils import Vector

FULL_SCALE_M = 0.01  # displacement shown red, as the face animation nodelet's default

# Blender 3.4's glTF importer (io_scene_gltf2 3.4) still spells numpy's bool np.bool, an alias that
# numpy 1.24 (Debian bookworm's) removed; without it, every import of a mesh with normals fails.
if "bool" not in vars(np):
    np.bool = bool


def fail(message):
    print("face_pictures_blender: " + message, file=sys.stderr)
    sys.exit(1)


def glb_json(path):
    """The glTF JSON chunk of a .glb file."""
    with open(path, "rb") as f:
        magic, _version, _length = struct.unpack("<4sII", f.read(12))
        chunk_length, chunk_type = struct.unpack("<I4s", f.read(8))
        if magic != b"glTF" or chunk_type != b"JSON":
            fail(f"{path} is not a glTF binary")
        return json.loads(f.read(chunk_length))


def expected_contents(path):
    gltf = glb_json(path)
    if len(gltf.get("meshes", [])) != 1 or len(gltf.get("animations", [])) != 1:
        fail(f"{path}: expected one mesh and one animation")
    primitive = gltf["meshes"][0]["primitives"][0]
    sampler = gltf["animations"][0]["samplers"][0]
    return {
        "vertices": gltf["accessors"][primitive["attributes"]["POSITION"]]["count"],
        "targets": len(primitive.get("targets", [])),
        "frames": gltf["accessors"][sampler["input"]]["count"],
    }


def import_glb(path):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.fps = 30
    bpy.ops.import_scene.gltf(filepath=path)
    meshes = [o for o in scene.objects if o.type == "MESH"]
    if len(meshes) != 1:
        fail(f"{path}: Blender imported {len(meshes)} meshes, expected 1")
    return scene, meshes[0]


def shape_key_frames(obj):
    """The frames of the shape keys' animation (its keyframes), from the active action or the NLA."""
    keys = obj.data.shape_keys
    if keys is None or keys.animation_data is None:
        return []
    actions = [keys.animation_data.action] if keys.animation_data.action else []
    for track in keys.animation_data.nla_tracks:
        actions += [strip.action for strip in track.strips if strip.action]
    frames = set()
    for action in actions:
        for curve in action.fcurves:
            frames.update(round(k.co.x, 3) for k in curve.keyframe_points)
    return sorted(frames)


def check_import(path, scene, obj):
    """Fails unless Blender's scene holds the file's mesh, shape keys and animation; returns the
    animation's frames, the basis and the shape keys' offsets."""
    want = expected_contents(path)
    mesh = obj.data
    if len(mesh.vertices) != want["vertices"]:
        fail(f"{path}: Blender's mesh has {len(mesh.vertices)} vertices, the file {want['vertices']}")
    keys = mesh.shape_keys
    blocks = list(keys.key_blocks) if keys else []
    if len(blocks) != want["targets"] + 1:  # and the basis
        fail(f"{path}: Blender made {max(0, len(blocks) - 1)} shape keys, the file has {want['targets']} morph targets")
    frames = shape_key_frames(obj)
    if len(frames) != want["frames"]:
        fail(f"{path}: Blender's animation has {len(frames)} keyframes, the file {want['frames']} frames")
    n = len(mesh.vertices)
    basis = np.empty(3 * n)
    blocks[0].data.foreach_get("co", basis)
    offsets = np.empty((len(blocks) - 1, 3 * n))
    for k, block in enumerate(blocks[1:]):
        block.data.foreach_get("co", offsets[k])
        offsets[k] -= basis
    values = np.empty((len(frames), len(blocks) - 1))
    for i, frame in enumerate(frames):
        scene.frame_set(int(math.floor(frame)), subframe=frame - math.floor(frame))
        values[i] = [b.value for b in blocks[1:]]
    swing = float((values.max(axis=0) - values.min(axis=0)).max())
    if swing < 0.01:
        fail(f"{path}: the shape-key values do not change over the animation (largest swing {swing:.4f})")
    print(f"face_pictures_blender: {os.path.basename(path)}: {n} vertices, {len(blocks) - 1} shape keys, "
          f"{len(frames)} keyframes, largest shape-key swing {swing:.3f}")
    return frames, basis.reshape(n, 3), offsets, values


def colour_by_displacement(obj, displacement):
    """A colour attribute of each vertex's displacement magnitude, as the rviz face_mesh shows it."""
    s = np.clip(np.linalg.norm(displacement, axis=1) / FULL_SCALE_M, 0.0, 1.0)
    t = np.clip(2.0 * s, 0.0, 1.0)
    u = np.clip(2.0 * s - 1.0, 0.0, 1.0)
    low = s < 0.5
    rgb = np.where(low[:, None], np.stack([0.6 + 0.4 * t, 0.7 + 0.2 * t, 0.8 * (1.0 - t)], axis=1),
                   np.stack([np.ones_like(u), 0.9 * (1.0 - u), np.zeros_like(u)], axis=1))
    srgb_to_linear = np.where(rgb <= 0.04045, rgb / 12.92, ((rgb + 0.055) / 1.055) ** 2.4)
    attribute = obj.data.color_attributes.new("displacement", "FLOAT_COLOR", "POINT")
    rgba = np.concatenate([srgb_to_linear, np.ones((len(s), 1))], axis=1)
    attribute.data.foreach_set("color", rgba.ravel())
    material = bpy.data.materials.new("displacement")
    material.use_nodes = True
    nodes = material.node_tree.nodes
    colour = nodes.new("ShaderNodeAttribute")
    colour.attribute_name = "displacement"
    bsdf = nodes["Principled BSDF"]
    bsdf.inputs["Roughness"].default_value = 0.6
    material.node_tree.links.new(colour.outputs["Color"], bsdf.inputs["Base Color"])
    obj.data.materials.clear()
    obj.data.materials.append(material)


def render(scene, obj, size, samples, out):
    """Cycles on the CPU: the face from the front and a little to its left, two lights."""
    corners = [obj.matrix_world @ Vector(c) for c in obj.bound_box]
    centre = sum(corners, Vector()) / 8.0
    extent = max((max(c[i] for c in corners) - min(c[i] for c in corners)) for i in range(3))
    # glTF's front (+z) is Blender's -y after import (y up -> z up).
    view = Vector((math.sin(math.radians(20)), -math.cos(math.radians(20)), 0.1)).normalized()
    camera = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
    camera.data.type = "ORTHO"
    camera.data.ortho_scale = 1.05 * extent
    camera.location = centre + 5.0 * extent * view
    camera.rotation_euler = (-view).to_track_quat("-Z", "Y").to_euler()
    scene.collection.objects.link(camera)
    scene.camera = camera
    for name, direction, energy in (("key", (0.6, -1.0, 0.8), 4.0), ("fill", (-1.0, -0.6, 0.2), 1.5)):
        light = bpy.data.objects.new(name, bpy.data.lights.new(name, "SUN"))
        light.data.energy = energy
        light.rotation_euler = (-Vector(direction)).to_track_quat("-Z", "Y").to_euler()
        scene.collection.objects.link(light)
    world = bpy.data.worlds.new("world")
    world.use_nodes = True
    world.node_tree.nodes["Background"].inputs["Color"].default_value = (0.02, 0.02, 0.025, 1.0)
    scene.world = world
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = samples
    scene.cycles.use_denoising = False
    scene.render.resolution_x = scene.render.resolution_y = size
    scene.render.resolution_percentage = 100
    scene.view_settings.view_transform = "Standard"  # sRGB, as the clip's frames
    scene.render.image_settings.file_format = "PNG"
    scene.render.filepath = out
    bpy.ops.render.render(write_still=True)


def picture(clip_frame, render_png, out, size):
    """The clip's image (scaled to the render's height) beside the render, as one PNG."""
    images = []
    for path in (clip_frame, render_png):
        image = bpy.data.images.load(path)
        w, h = image.size
        pixels = np.empty(w * h * 4, dtype=np.float32)
        image.pixels.foreach_get(pixels)
        images.append(pixels.reshape(h, w, 4))
        bpy.data.images.remove(image)
    frame, face = images
    rows = (np.arange(size) * frame.shape[0] / size).astype(int)
    width = int(round(frame.shape[1] * size / frame.shape[0]))
    cols = (np.arange(width) * frame.shape[1] / width).astype(int)
    frame = frame[rows][:, cols]
    both = np.concatenate([frame, face], axis=1)
    out_image = bpy.data.images.new("picture", both.shape[1], both.shape[0], alpha=False)
    # The clip's PNG is sRGB like the render: no colour conversion on the way out.
    out_image.colorspace_settings.name = "Non-Color"
    out_image.pixels.foreach_set(both.ravel())
    settings = bpy.context.scene.render.image_settings
    settings.file_format = "PNG"
    settings.color_mode = "RGB"
    settings.color_depth = "8"
    settings.compression = 100
    out_image.save_render(out, scene=bpy.context.scene)


def main():
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    parser = argparse.ArgumentParser(prog="face_pictures_blender")
    parser.add_argument("--clip", required=True, help="the clip's folder of frame_NNNNN.png")
    parser.add_argument("--size", type=int, default=256, help="render height and width, pixels")
    parser.add_argument("--samples", type=int, default=32, help="Cycles samples a pixel")
    parser.add_argument("pictures", nargs="+", help="OUT.png=IN.glb")
    args = parser.parse_args(argv)
    chosen = None
    for spec in args.pictures:
        out, glb = spec.split("=", 1)
        scene, obj = import_glb(glb)
        frames, basis, offsets, values = check_import(glb, scene, obj)
        if chosen is None:
            # From the first frame: the clip's layout is its first frame (the base mesh of a compact
            # morph set holds each component's range, so it is not the rest).
            motion = [np.sqrt(3.0 * np.mean(np.square((v - values[0]) @ offsets))) for v in values]
            chosen = int(np.argmax(motion))
            print(f"face_pictures_blender: frame {chosen} of {len(frames)} (the first file's largest motion, "
                  f"RMS {1e3 * motion[chosen]:.2f} mm)")
        if chosen >= len(frames):
            fail(f"{glb} has {len(frames)} frames, fewer than the first file")
        clip_frame = os.path.join(args.clip, f"frame_{chosen:05d}.png")
        if not os.path.isfile(clip_frame):
            fail(f"no clip frame {clip_frame}")
        frame = frames[chosen]
        scene.frame_set(int(math.floor(frame)), subframe=frame - math.floor(frame))
        displacement = ((values[chosen] - values[0]) @ offsets).reshape(-1, 3)
        colour_by_displacement(obj, displacement)
        render_png = out + ".render.png"
        render(scene, obj, args.size, args.samples, render_png)
        picture(clip_frame, render_png, out, args.size)
        os.remove(render_png)
        print(f"face_pictures_blender: wrote {out}")


main()
