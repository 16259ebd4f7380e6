// Plays a glTF binary with three.js (npm package three) as a web page would, without a browser:
//   node play_gltf_three.mjs THREE_PACKAGE_DIR FILE.glb TIME...
// GLTFLoader parses the file, an AnimationMixer plays its first animation once (held at its end),
// and the mixer is advanced from 0 to each TIME (seconds, ascending). Prints lines of words:
//   vertices N                       the morphed mesh's vertex count
//   duration SECONDS                 the animation's
//   names NAME...                    its morph targets (morphTargetDictionary order)
//   frame TIME INFLUENCE...          per TIME, the mesh's morphTargetInfluences
// Exit 0, 1 when the file has no morphed mesh or no animation,
// 2 when three.js cannot be loaded or the file cannot be parsed.
import fs from 'fs';
import path from 'path';
import {pathToFileURL} from 'url';

const [packageDir, file, ...timeArgs] = process.argv.slice(2);
let THREE, GLTFLoader;
try {
  // GLTFLoader imports 'three' by name, which resolves (inside the package) to this same module.
  THREE = await import(pathToFileURL(path.join(packageDir, 'build', 'three.module.js')).href);
  ({GLTFLoader} = await import(pathToFileURL(path.join(packageDir, 'examples', 'jsm', 'loaders', 'GLTFLoader.js')).href));
} catch (e) {
  console.error('cannot load three.js from ' + packageDir + ': ' + e.message);
  process.exit(2);
}

const bytes = fs.readFileSync(file);
const data = bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.byteLength);
let gltf;
try {
  gltf = await new GLTFLoader().parseAsync(data, '');
} catch (e) {
  console.error('GLTFLoader cannot parse ' + file + ': ' + e);
  process.exit(2);
}

let mesh = null;
gltf.scene.traverse((o) => {
  if (!mesh && o.isMesh && o.morphTargetInfluences && o.morphTargetInfluences.length > 0) mesh = o;
});
if (!mesh) {
  console.error(file + ': no mesh with morph targets');
  process.exit(1);
}
if (gltf.animations.length === 0) {
  console.error(file + ': no animation');
  process.exit(1);
}

const names = new Array(mesh.morphTargetInfluences.length).fill('');
for (const [name, index] of Object.entries(mesh.morphTargetDictionary || {})) names[index] = name;
const mixer = new THREE.AnimationMixer(gltf.scene);
const action = mixer.clipAction(gltf.animations[0]);
action.setLoop(THREE.LoopOnce, 1);
action.clampWhenFinished = true;
action.play();

const lines = [
  `vertices ${mesh.geometry.attributes.position.count}`,
  `duration ${gltf.animations[0].duration}`,
  `names ${names.join(' ')}`,
];
let now = 0;
for (const arg of timeArgs) {
  const t = Number(arg);
  mixer.update(t - now);
  now = t;
  lines.push(`frame ${t} ${Array.from(mesh.morphTargetInfluences).join(' ')}`);
}
console.log(lines.join('\n'));
