// The real-time face: the selected track's face asset as glTF morph targets, driven by its baked weights.
import * as THREE from "./vendor/three-bundle.min.js";

export class Preview {
  constructor(canvas) {
    this.canvas = canvas;
    this.renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(window.devicePixelRatio || 1);
    this.renderer.outputColorSpace = THREE.SRGBColorSpace;
    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color(0x2a2d33);
    this.scene.add(new THREE.HemisphereLight(0xffffff, 0x404048, 1.6));
    const key = new THREE.DirectionalLight(0xffffff, 2.2);
    key.position.set(0.6, 0.8, 1.0);
    this.scene.add(key);
    this.camera3 = new THREE.PerspectiveCamera(25, 1, 0.01, 100);
    this.controls = new THREE.OrbitControls(this.camera3, canvas);
    this.controls.enableDamping = false;
    this.controls.addEventListener("change", () => { this.dirty = true; });
    this.meshes = [];
    this.faces = new Map();  // url -> { root, meshes, centre, size }: each track's face, loaded once
    this.dirty = true;
    this.shown = -1;
    this.frames = 0;
    this.rendered = 0;
    new ResizeObserver(() => this.resize()).observe(canvas);
  }

  // Show the face at url (loaded the first time), hiding the one shown before.
  async load(url) {
    let face = this.faces.get(url);
    if (!face) {
      const gltf = await new THREE.GLTFLoader().loadAsync(url);
      const meshes = [];
      gltf.scene.traverse((object) => {
        if (object.isMesh && object.morphTargetInfluences) meshes.push({ mesh: object, map: [] });
      });
      const box = new THREE.Box3().setFromObject(gltf.scene);
      face = { root: gltf.scene, meshes, centre: box.getCenter(new THREE.Vector3()), size: box.getSize(new THREE.Vector3()) };
      this.faces.set(url, face);
      this.scene.add(face.root);
    }
    for (const other of this.faces.values()) other.root.visible = other === face;
    const first = !this.root;
    this.root = face.root;
    this.meshes = face.meshes;
    this.centre = face.centre;
    this.size = face.size;
    if (first) this.camera("front");
    this.dirty = true;
  }

  summary() {
    const targets = this.meshes.reduce((n, m) => n + m.mesh.morphTargetInfluences.length, 0);
    return `${this.meshes.length} meshes, ${targets} morph targets`;
  }

  // channels: the baked blend-shape names; weights: frames x channels, row-major.
  setWeights(channels, weights, frames) {
    const column = new Map(channels.map((name, i) => [name, i]));
    for (const entry of this.meshes) {
      const names = Object.keys(entry.mesh.morphTargetDictionary || {});
      entry.map = [];
      for (const name of names) {
        const c = column.get(name);
        if (c !== undefined) entry.map.push([entry.mesh.morphTargetDictionary[name], c]);
      }
    }
    this.channels = channels.length;
    this.weights = weights;
    this.frames = frames;
    this.dirty = true;
  }

  // Show a (fractional) frame: weights blended between the two nearest baked frames.
  // Nothing is drawn when neither the frame, the weights nor the camera changed.
  show(frame) {
    if (!this.weights || this.frames === 0) return;
    const f = Math.min(Math.max(frame, 0), this.frames - 1);
    if (!this.dirty && f === this.shown) return;
    this.dirty = false;
    this.shown = f;
    const f0 = Math.floor(f), f1 = Math.min(f0 + 1, this.frames - 1), a = f - f0;
    const n = this.channels, w = this.weights;
    for (const { mesh, map } of this.meshes) {
      const influences = mesh.morphTargetInfluences;
      for (const [target, c] of map) influences[target] = w[f0 * n + c] * (1 - a) + w[f1 * n + c] * a;
    }
    this.renderer.render(this.scene, this.camera3);
    this.rendered += 1;
  }

  camera(name) {
    if (!this.centre) return;
    const height = Math.max(this.size.y, this.size.x);
    const distance = (height * 0.62) / Math.tan(THREE.MathUtils.degToRad(this.camera3.fov / 2));
    const angle = name === "threeQuarter" ? THREE.MathUtils.degToRad(35) : 0;
    this.camera3.position.set(
      this.centre.x + Math.sin(angle) * distance, this.centre.y + height * 0.02, this.centre.z + Math.cos(angle) * distance,
    );
    this.controls.target.copy(this.centre);
    this.camera3.near = distance / 50;
    this.camera3.far = distance * 50;
    this.camera3.updateProjectionMatrix();
    this.controls.update();
    this.dirty = true;
  }

  resize() {
    const { clientWidth: w, clientHeight: h } = this.canvas;
    if (!w || !h) return;
    this.renderer.setSize(w, h, false);
    this.camera3.aspect = w / h;
    this.camera3.updateProjectionMatrix();
    this.dirty = true;
  }
}
