// Gripper geometry: the wireframe as thin boxes merged into one geometry (the selected
// and hovered grasps, drawn solid on top of the outlines), and as 1-px lines (the
// hand-placed gripper).

import * as THREE from 'three';
import { mergeGeometries } from 'three/examples/jsm/utils/BufferGeometryUtils.js';
import { GRIPPER_SEGMENTS } from '../lib/grasps';

export function gripperBarsGeometry(thickness = 0.0025): THREE.BufferGeometry {
  const parts = GRIPPER_SEGMENTS.map(([a, b]) => {
    const va = new THREE.Vector3(...a), vb = new THREE.Vector3(...b);
    const len = va.distanceTo(vb);
    const box = new THREE.BoxGeometry(thickness, thickness, len + thickness);
    // Boxes are built along z, then turned onto the segment.
    const dir = vb.clone().sub(va).normalize();
    const q = new THREE.Quaternion().setFromUnitVectors(new THREE.Vector3(0, 0, 1), dir);
    box.applyQuaternion(q);
    box.translate((a[0] + b[0]) / 2, (a[1] + b[1]) / 2, (a[2] + b[2]) / 2);
    return box;
  });
  const merged = mergeGeometries(parts, false)!;
  merged.computeBoundingSphere();
  return merged;
}

export function gripperLines(color: THREE.ColorRepresentation, linewidth = 1): THREE.LineSegments {
  const pos: number[] = [];
  for (const [a, b] of GRIPPER_SEGMENTS) pos.push(...a, ...b);
  const g = new THREE.BufferGeometry();
  g.setAttribute('position', new THREE.Float32BufferAttribute(pos, 3));
  return new THREE.LineSegments(g, new THREE.LineBasicMaterial({ color, linewidth, depthTest: false, transparent: true }));
}

/** One gripper as solid bars drawn over everything (a highlight). */
export function gripperBars(color: THREE.ColorRepresentation, thickness = 0.0015): THREE.Mesh {
  return new THREE.Mesh(gripperBarsGeometry(thickness), new THREE.MeshBasicMaterial({ color, depthTest: false, transparent: true }));
}
