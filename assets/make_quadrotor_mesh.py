#!/usr/bin/env python
"""Build a Crazyflie-style "+" quadrotor mesh and write it as binary glTF.

Run as::

    python assets/make_quadrotor_mesh.py

Everything is written next to this script (the ``assets/`` folder):

* ``quadrotor.glb``           whole vehicle, propellers included (static use)
* ``quadrotor_body.glb``      everything except the propellers
* ``propeller.glb``           one dark propeller, hub centre at the origin,
                              spin axis +z, shaped for spin direction +1
* ``propeller_mirrored.glb``  the same propeller mirrored (shaped for spin -1)
* ``propeller_front.glb``     the red front propeller (rotor 1, spin -1)
* ``quadrotor_layout.json``   hub positions, spin directions, prop radius,
                              arm length

Conventions
-----------
Units are metres.  Body frame: x forward, y left, z up, origin at the
(estimated) centre of mass.  "+" layout: rotor 1 on +x, rotor 2 on +y,
rotor 3 on -x, rotor 4 on -y, arm length L = 0.046 m from the origin to each
rotor axis.  Spin direction +1 means counter-clockwise seen from above
(positive rotation about +z), -1 clockwise; rotors 1 and 3 are -1 (clockwise:
their reaction on the body is the +kM·ω² yaw moment of report eq. 2), rotors
2 and 4 are +1.

Coordinates are written exactly as in the body frame (z up).  They are *not*
converted to glTF's y-up convention: a z-up viewer such as viser shows the
vehicle upright, a y-up glTF viewer shows it lying on its back/side.

The script only needs numpy and trimesh, uses no randomness and no network,
and produces byte-identical files on every run.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import trimesh

OUT_DIR = Path(__file__).resolve().parent

# --------------------------------------------------------------------------
# Dimensions (metres)
# --------------------------------------------------------------------------
ARM_LENGTH = 0.046  # origin to rotor axis
PROP_RADIUS = 0.022  # hub axis to blade tip
# rotors 1..4, +1 = CCW about +z. Rotors 1 and 3 put the reaction moment +kM·ω² about +b3 on the
# body (report eq. 2: M1 - M2 + M3 - M4), so they spin clockwise seen from above (-1).
SPIN_DIRECTIONS = (-1, 1, -1, 1)

PCB_SIZE = 0.030  # square PCB plate
PCB_T = 0.0016  # PCB thickness
PCB_CORNER = 0.004
DECK_SIZE = 0.022  # electronics block on top of the PCB
DECK_T = 0.0034
CHIP_SIZE = 0.007
CHIP_T = 0.0010  # PCB + deck + chip = 6 mm total body height

BATTERY_X, BATTERY_Y, BATTERY_T = 0.024, 0.017, 0.0060

ARM_W = 0.0042
ARM_T = 0.0018
ARM_START = 0.012  # arms start inside the PCB outline so they overlap it

MOTOR_R = 0.0035  # 7 mm diameter
MOTOR_H = 0.012  # 12 mm tall
MOTOR_Z0 = -0.0020  # bottom of the motor can (design frame, PCB bottom = 0)
MOUNT_R = 0.0047  # motor mount sleeve
MOUNT_Z0, MOUNT_Z1 = -0.0035, 0.0030
SHAFT_R = 0.00045

HUB_R = 0.0024  # propeller hub
HUB_H = 0.0028
HUB_GAP = 0.0004  # gap between motor top and propeller hub

# rough component masses (kg), used only to put the origin at the CoM
MASS_PCB_AND_ELECTRONICS = 0.0075
MASS_BATTERY = 0.0071
MASS_ARM = 0.0003
MASS_MOTOR = 0.0027
MASS_MOUNT = 0.0004
MASS_PROP = 0.0003

CYL_SECTIONS = 32
CREASE_DEG = 35.0  # edges sharper than this are shaded as hard edges

# --------------------------------------------------------------------------
# Colours (sRGB 0..255, alpha) and glTF material parameters per part type
# --------------------------------------------------------------------------
COLORS = {
    "pcb": (28, 30, 34, 255),
    "deck": (48, 52, 60, 255),
    "chip": (14, 14, 16, 255),
    "arrow": (235, 235, 235, 255),
    "led_front": (255, 40, 30, 255),
    "led_rear": (40, 110, 255, 255),
    "battery": (150, 160, 172, 255),
    "battery_label": (230, 180, 40, 255),
    "arm": (70, 72, 78, 255),
    "arm_front": (205, 30, 35, 255),
    "mount": (225, 225, 220, 255),
    "motor": (185, 188, 192, 255),
    "shaft": (120, 122, 126, 255),
    "prop": (45, 46, 50, 255),
    "prop_front": (210, 30, 35, 255),
}
# name -> (metallicFactor, roughnessFactor, emissive rgb 0..1 or None)
MATERIALS = {
    "pcb": (0.0, 0.55, None),
    "deck": (0.0, 0.6, None),
    "chip": (0.0, 0.4, None),
    "arrow": (0.0, 0.5, None),
    "led_front": (0.0, 0.3, (1.0, 0.15, 0.1)),
    "led_rear": (0.0, 0.3, (0.15, 0.4, 1.0)),
    "battery": (0.3, 0.45, None),
    "battery_label": (0.0, 0.6, None),
    "arm": (0.0, 0.55, None),
    "arm_front": (0.0, 0.5, None),
    "mount": (0.0, 0.7, None),
    "motor": (0.35, 0.35, None),
    "shaft": (0.4, 0.4, None),
    "prop": (0.0, 0.45, None),
    "prop_front": (0.0, 0.45, None),
}


# --------------------------------------------------------------------------
# Geometry helpers
# --------------------------------------------------------------------------
def rounded_rect(w: float, h: float, r: float, seg: int = 6) -> np.ndarray:
    """Counter-clockwise outline of a w x h rectangle with corner radius r."""
    cx, cy = w / 2 - r, h / 2 - r
    pts = []
    for (sx, sy), a0 in (((1, 1), 0.0), ((-1, 1), 90.0), ((-1, -1), 180.0), ((1, -1), 270.0)):
        for a in np.radians(np.linspace(a0, a0 + 90.0, seg + 1)):
            pts.append((sx * cx + r * np.cos(a), sy * cy + r * np.sin(a)))
    return np.asarray(pts)


def rect(x0: float, x1: float, y0: float, y1: float) -> np.ndarray:
    return np.array([(x0, y0), (x1, y0), (x1, y1), (x0, y1)], dtype=float)


def prism(outline: np.ndarray, z0: float, z1: float) -> trimesh.Trimesh:
    """Extrude a convex counter-clockwise 2D outline from z0 to z1."""
    n = len(outline)
    bottom = np.column_stack([outline, np.full(n, z0)])
    top = np.column_stack([outline, np.full(n, z1)])
    verts = np.vstack([bottom, top])
    i = np.arange(n)
    j = (i + 1) % n
    sides = np.vstack([np.column_stack([i, j, n + j]), np.column_stack([i, n + j, n + i])])
    k = np.arange(1, n - 1)
    top_cap = np.column_stack([np.full(n - 2, n), n + k, n + k + 1])
    bottom_cap = np.column_stack([np.zeros(n - 2, dtype=int), k + 1, k])
    faces = np.vstack([sides, top_cap, bottom_cap])
    return trimesh.Trimesh(verts, faces, process=False)


def cylinder(radius: float, z0: float, z1: float, x: float = 0.0, y: float = 0.0,
             sections: int = CYL_SECTIONS) -> trimesh.Trimesh:
    a = np.linspace(0.0, 2 * np.pi, sections, endpoint=False)
    outline = np.column_stack([x + radius * np.cos(a), y + radius * np.sin(a)])
    return prism(outline, z0, z1)


def rot_z(angle: float) -> np.ndarray:
    return trimesh.transformations.rotation_matrix(angle, (0, 0, 1))


def translate(v) -> np.ndarray:
    return trimesh.transformations.translation_matrix(v)


def blade(spin: int) -> trimesh.Trimesh:
    """One twisted, tapered propeller blade along +x, hub axis = z axis.

    For spin = +1 (counter-clockwise about +z) the blade moves towards +y, so
    the leading edge is on the +y side and is raised (positive pitch) to push
    air down.  spin = -1 gives the mirror image.
    """
    n_span, n_sec = 22, 14
    r_root = 0.0016
    u = np.linspace(0.0, 1.0, n_span)
    r = r_root + (PROP_RADIUS - r_root) * np.sin(u * np.pi / 2)  # denser at tip
    rr = r / PROP_RADIUS
    chord = np.interp(rr, [0.07, 0.20, 0.35, 0.60, 0.80, 0.92, 0.98, 1.00],
                      [0.0030, 0.0050, 0.0060, 0.0056, 0.0048, 0.0038, 0.0024, 0.0007])
    thick = np.interp(rr, [0.0, 0.3, 1.0], [0.0008, 0.0006, 0.00028])
    pitch = 0.017  # geometric pitch (m per revolution)
    theta = np.minimum(np.arctan(pitch / (2 * np.pi * r)), np.radians(24.0))
    sweep = -0.0009 * rr**2  # tip swept back (towards the trailing edge)

    phi = np.linspace(0.0, 2 * np.pi, n_sec, endpoint=False)
    rings = []
    for ri, c, t, th, sw in zip(r, chord, thick, theta, sweep, strict=True):
        s = 0.5 * c * np.cos(phi)  # chordwise, + = leading edge
        h = 0.5 * t * np.sin(phi) + 0.04 * c * (1.0 - (2.0 * s / c) ** 2)  # camber
        s = s + sw
        y = s * np.cos(th) - h * np.sin(th)
        z = s * np.sin(th) + h * np.cos(th)
        rings.append(np.column_stack([np.full(n_sec, ri), y, z]))
    verts = np.vstack(rings)

    faces = []
    for i in range(n_span - 1):
        for k in range(n_sec):
            a, b = i * n_sec + k, i * n_sec + (k + 1) % n_sec
            faces.append((a, b, b + n_sec))
            faces.append((a, b + n_sec, a + n_sec))
    # end caps (fans around the ring centroids)
    root_c = len(verts)
    tip_c = root_c + 1
    verts = np.vstack([verts, rings[0].mean(axis=0), rings[-1].mean(axis=0)])
    last = (n_span - 1) * n_sec
    for k in range(n_sec):
        k1 = (k + 1) % n_sec
        faces.append((root_c, k1, k))
        faces.append((tip_c, last + k, last + k1))
    mesh = trimesh.Trimesh(verts, np.asarray(faces), process=False)
    if spin < 0:
        mesh.apply_transform(np.diag([1.0, -1.0, 1.0, 1.0]))  # flips winding too
    return mesh


def propeller(spin: int) -> trimesh.Trimesh:
    """Two-blade propeller, hub centre at the origin, spin axis +z."""
    b1 = blade(spin)
    b2 = b1.copy()
    b2.apply_transform(rot_z(np.pi))
    hub = cylinder(HUB_R, -HUB_H / 2, HUB_H / 2, sections=24)
    cap = cylinder(0.0009, HUB_H / 2, HUB_H / 2 + 0.0004, sections=12)  # shaft nut
    prop = trimesh.util.concatenate([b1, b2, hub, cap])
    # the swept, rounded tip pokes slightly past r = PROP_RADIUS: scale the
    # plan view so the blade tips sit exactly on the nominal radius
    r_max = np.hypot(prop.vertices[:, 0], prop.vertices[:, 1]).max()
    prop.apply_scale([PROP_RADIUS / r_max, PROP_RADIUS / r_max, 1.0])
    return prop


# --------------------------------------------------------------------------
# Shading: split vertices at hard edges, compute normals, apply a colour
# --------------------------------------------------------------------------
def finish(mesh: trimesh.Trimesh, color, crease_deg: float = CREASE_DEG) -> trimesh.Trimesh:
    """Return a render-ready copy of ``mesh`` with explicit vertex normals.

    Vertices are shared only across edges flatter than ``crease_deg`` so
    boxes get crisp edges and cylinders/blades look smooth.
    """
    verts = np.asarray(mesh.vertices, dtype=float)
    faces = np.asarray(mesh.faces, dtype=np.int64)
    # weld coincident positions (parts are built from separate pieces)
    key = np.round(verts / 1e-9).astype(np.int64)
    _, weld = np.unique(key, axis=0, return_inverse=True)
    weld = weld.reshape(-1)
    corner_v = weld[faces].reshape(-1)  # welded vertex id per face corner
    corner_f = np.repeat(np.arange(len(faces)), 3)

    tri = verts[faces]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area2 = np.linalg.norm(cross, axis=1)
    fn = cross / np.maximum(area2, 1e-30)[:, None]
    cos_t = np.cos(np.radians(crease_deg))

    order = np.argsort(corner_v, kind="stable")
    bounds = np.flatnonzero(np.diff(corner_v[order])) + 1
    normals = np.zeros((len(corner_v), 3))
    for group in np.split(order, bounds):
        fs = corner_f[group]
        n_f = fn[fs]
        similar = (n_f @ n_f.T) > cos_t  # faces around this vertex on the same "side"
        acc = (similar * area2[fs][None, :]) @ n_f
        normals[group] = acc / np.maximum(np.linalg.norm(acc, axis=1), 1e-30)[:, None]

    # one output vertex per (welded position, quantised normal)
    nkey = np.round(normals * 1e4).astype(np.int64)
    full_key = np.column_stack([corner_v, nkey])
    _, first, inverse = np.unique(full_key, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)
    out_v = verts[faces.reshape(-1)][first]
    out_n = normals[first]
    out_f = inverse.reshape(-1, 3)
    colors = np.tile(np.asarray(color, dtype=np.uint8), (len(out_v), 1))
    return trimesh.Trimesh(out_v, out_f, vertex_normals=out_n, vertex_colors=colors, process=False)


# --------------------------------------------------------------------------
# Vehicle assembly (design frame: z = 0 at the PCB bottom, then shifted)
# --------------------------------------------------------------------------
def body_parts() -> list[tuple[str, str, trimesh.Trimesh, float]]:
    """(node name, colour/material key, mesh, mass) for every non-propeller part."""
    parts = []
    z_pcb = PCB_T
    z_deck = z_pcb + DECK_T
    parts.append(("body_pcb", "pcb", prism(rounded_rect(PCB_SIZE, PCB_SIZE, PCB_CORNER), 0.0, z_pcb),
                  MASS_PCB_AND_ELECTRONICS * 0.5))
    parts.append(("body_deck", "deck", prism(rounded_rect(DECK_SIZE, DECK_SIZE, 0.0025), z_pcb, z_deck),
                  MASS_PCB_AND_ELECTRONICS * 0.45))
    chip = prism(rounded_rect(CHIP_SIZE, CHIP_SIZE, 0.0006, seg=2), z_deck, z_deck + CHIP_T)
    chip.apply_translation((-0.0035, 0.0, 0.0))
    parts.append(("body_chip", "chip", chip, MASS_PCB_AND_ELECTRONICS * 0.05))
    # white forward arrow on the deck
    arrow = prism(np.array([(0.0095, 0.0), (0.0015, 0.0040), (0.0015, -0.0040)]),
                  z_deck, z_deck + 0.0002)
    parts.append(("body_arrow", "arrow", arrow, 0.0))
    # LEDs on the PCB rim: red at the nose, two blue at the back
    parts.append(("led_front", "led_front",
                  prism(rect(0.0128, 0.0148, -0.0010, 0.0010), z_pcb, z_pcb + 0.0008), 0.0))
    for side, y in (("left", 0.0045), ("right", -0.0045)):
        parts.append((f"led_rear_{side}", "led_rear",
                      prism(rect(-0.0148, -0.0128, y - 0.0008, y + 0.0008), z_pcb, z_pcb + 0.0008), 0.0))
    # battery underneath, with a coloured label band around it
    parts.append(("battery", "battery",
                  prism(rounded_rect(BATTERY_X, BATTERY_Y, 0.0012), -BATTERY_T - 0.0001, -0.0001),
                  MASS_BATTERY))
    parts.append(("battery_label", "battery_label",
                  prism(rounded_rect(0.007, BATTERY_Y + 0.0003, 0.0002, seg=2),
                        -BATTERY_T - 0.00025, -0.0003), 0.0))

    for k in range(4):
        yaw = rot_z(k * np.pi / 2)
        front = k == 0
        arm = prism(rect(ARM_START, ARM_LENGTH, -ARM_W / 2, ARM_W / 2),
                    (PCB_T - ARM_T) / 2, (PCB_T + ARM_T) / 2)
        arm.apply_transform(yaw)
        parts.append((f"arm_{k + 1}", "arm_front" if front else "arm", arm, MASS_ARM))
        mount = cylinder(MOUNT_R, MOUNT_Z0, MOUNT_Z1, x=ARM_LENGTH)
        mount.apply_transform(yaw)
        parts.append((f"motor_mount_{k + 1}", "mount", mount, MASS_MOUNT))
        motor = cylinder(MOTOR_R, MOTOR_Z0, MOTOR_Z0 + MOTOR_H, x=ARM_LENGTH)
        motor.apply_transform(yaw)
        parts.append((f"motor_{k + 1}", "motor", motor, MASS_MOTOR))
        shaft = cylinder(SHAFT_R, MOTOR_Z0 + MOTOR_H, hub_z_design(), x=ARM_LENGTH, sections=12)
        shaft.apply_transform(yaw)
        parts.append((f"shaft_{k + 1}", "shaft", shaft, 0.0))
    return parts


def hub_z_design() -> float:
    """z of the propeller hub centre in the design frame."""
    return MOTOR_Z0 + MOTOR_H + HUB_GAP + HUB_H / 2


def com_offset(parts) -> np.ndarray:
    """Mass-weighted centre of the parts (part mass at its volume centroid)."""
    masses = [m for _, _, _, m in parts] + [MASS_PROP] * 4
    centres = [mesh.center_mass for _, _, mesh, _ in parts]
    centres += [np.array([0.0, 0.0, hub_z_design()])] * 4  # props (x/y cancel out)
    com = np.average(np.asarray(centres), axis=0, weights=masses)
    # the vehicle is symmetric in x/y up to tiny decorations: keep the rotor
    # axes exactly on the nominal layout and only shift along z
    return np.array([0.0, 0.0, com[2]])


# --------------------------------------------------------------------------
# glTF export
# --------------------------------------------------------------------------
def _material_postprocessor(material_of: dict[str, str]):
    """Give every primitive an explicit PBR material.

    trimesh writes vertex-coloured meshes without a material; glTF viewers
    (three.js included) then use the spec default metallic=1/roughness=1,
    which renders almost black without an environment map.  The material is
    white so the COLOR_0 vertex colours show unchanged.
    """

    def post(tree: dict) -> None:
        materials = tree.setdefault("materials", [])
        cache: dict[str, int] = {}
        for mesh in tree.get("meshes", []):
            key = material_of[mesh["name"]]
            if key not in cache:
                metallic, rough, emissive = MATERIALS[key]
                mat = {
                    "name": key,
                    "pbrMetallicRoughness": {
                        "baseColorFactor": [1.0, 1.0, 1.0, 1.0],
                        "metallicFactor": metallic,
                        "roughnessFactor": rough,
                    },
                }
                if emissive is not None:
                    mat["emissiveFactor"] = list(emissive)
                cache[key] = len(materials)
                materials.append(mat)
            for prim in mesh["primitives"]:
                prim["material"] = cache[key]

    return post


def write_glb(path: Path, nodes) -> None:
    """nodes: list of (node name, geometry name, mesh, colour key, 4x4 transform)."""
    scene = trimesh.Scene(base_frame="quadrotor")
    material_of = {}
    for node, geom, mesh, key, matrix in nodes:
        if geom not in scene.geometry:
            scene.geometry[geom] = mesh
            material_of[geom] = key
        scene.graph.update(frame_from=scene.graph.base_frame, frame_to=node,
                           matrix=matrix, geometry=geom)
    data = trimesh.exchange.gltf.export_glb(
        scene, include_normals=True, tree_postprocessor=_material_postprocessor(material_of))
    path.write_bytes(data)


def main() -> None:
    parts = body_parts()
    shift = -com_offset(parts)
    hub_z = hub_z_design() + shift[2]

    eye = np.eye(4)
    body_nodes = []
    for name, key, mesh, _ in parts:
        m = mesh.copy()
        m.apply_translation(shift)
        body_nodes.append((name, name, finish(m, COLORS[key]), key, eye))

    props = {
        "propeller": (finish(propeller(+1), COLORS["prop"]), "prop"),
        "propeller_mirrored": (finish(propeller(-1), COLORS["prop"]), "prop"),
        "propeller_front": (finish(propeller(SPIN_DIRECTIONS[0]), COLORS["prop_front"]), "prop_front"),
    }
    prop_of_rotor = []
    for k, spin in enumerate(SPIN_DIRECTIONS):
        if k == 0:
            prop_of_rotor.append("propeller_front")
        else:
            prop_of_rotor.append("propeller" if spin > 0 else "propeller_mirrored")

    hubs = []
    prop_nodes = []
    for k in range(4):
        a = k * np.pi / 2
        hub = np.array([ARM_LENGTH * np.cos(a), ARM_LENGTH * np.sin(a), hub_z])
        hub[np.abs(hub) < 1e-15] = 0.0
        hubs.append(hub)
        # blades at 45 degrees to the arms in the static model
        matrix = translate(hub) @ rot_z(a + np.pi / 4)
        mesh, key = props[prop_of_rotor[k]]
        prop_nodes.append((f"prop_{k + 1}", prop_of_rotor[k], mesh, key, matrix))

    write_glb(OUT_DIR / "quadrotor.glb", body_nodes + prop_nodes)
    write_glb(OUT_DIR / "quadrotor_body.glb", body_nodes)
    for name, (mesh, key) in props.items():
        write_glb(OUT_DIR / f"{name}.glb", [(name, name, mesh, key, eye)])

    layout = {
        "units": "m",
        "frame": "body frame: x forward, y left, z up, origin at the estimated centre of mass",
        "layout": "+ (rotor 1 +x, rotor 2 +y, rotor 3 -x, rotor 4 -y)",
        "arm_length": ARM_LENGTH,
        "prop_radius": PROP_RADIUS,
        "rotor_order": [1, 2, 3, 4],
        "hub_positions": [[round(float(c), 6) for c in h] for h in hubs],
        "spin_directions": list(SPIN_DIRECTIONS),
        "spin_direction_convention": "+1 = counter-clockwise seen from above (positive rotation "
                                     "about body +z), -1 = clockwise",
        "propeller_meshes": [f"{p}.glb" for p in prop_of_rotor],
        "propeller_frame": "propeller*.glb: origin at the hub centre (= hub_positions entry), "
                           "spin axis +z, blades along +-x at zero rotation angle",
        "body_mesh": "quadrotor_body.glb",
        "full_mesh": "quadrotor.glb",
    }
    text = json.dumps(layout, indent=2)
    # put short lists (numbers, file names) on one line for readability
    text = re.sub(r"\[\s+([^\[\]{}]*?)\s+\]",
                  lambda m: "[" + ", ".join(p.strip() for p in m.group(1).split(",")) + "]", text)
    (OUT_DIR / "quadrotor_layout.json").write_text(text + "\n")

    total = sum(len(n[2].faces) for n in body_nodes) + sum(len(n[2].faces) for n in prop_nodes)
    assert total < 20000, total
    print(f"wrote {OUT_DIR}: {total} triangles in quadrotor.glb, hub z = {hub_z:.4f} m")


if __name__ == "__main__":
    main()
