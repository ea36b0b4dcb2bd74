// The assetjump viewer page: loads the analysis asset (all its parts, with the asset's
// materials and textures), drives it with player.js, and
// offers seed, steering, schedule, blend and speed controls with a frames-per-second
// readout.
//
// URL parameters (all optional): file (asset URL; default from config.json), seed, blend,
// mode, schedule, steer, loop (frames of a fixed loop instead of endless play). Test mode, used by the headless-browser tests:
//   clock=fixed&duration=10&tick=60&samples=1.5,3.25,...&size=320x240
// plays `duration` seconds of simulated time in steps of 1/tick s (plus the sample times)
// without waiting for real time, then publishes window.__result =
//   {ok, samples: [{t, influences, frame, sourceFrame}], steps, ...}.
import * as THREE from "three";
import { GLTFLoader } from "three/addons/loaders/GLTFLoader.js";
import { MeshoptDecoder } from "three/addons/libs/meshopt_decoder.module.js";
import { OrbitControls } from "three/addons/controls/OrbitControls.js";
import { createPlayer, loadAnalysis } from "./player.js";

const params = new URLSearchParams(location.search);
const $ = (id) => document.getElementById(id);
const fixedClock = params.get("clock") === "fixed";

function parseBlend(v) {
  return v === "auto" ? "auto" : Number(v);
}

function parseSeed(v) {
  const s = String(v ?? "0").trim();
  if (!/^-?\d+$/.test(s)) throw new Error(`seed: expected an integer, got ${s}`);
  const n = Number(s);
  return Number.isSafeInteger(n) ? n : s;
}

async function main() {
  let config = { seed: 0 };
  if (!params.get("file")) config = { ...config, ...(await (await fetch("config.json")).json()) };
  const file = params.get("file") || config.file;
  const [width, height] = (params.get("size") || "").split("x").map(Number);
  const sized = width > 0 && height > 0;
  if (params.get("panel") === "0") $("panel").style.display = "none";

  const renderer = new THREE.WebGLRenderer({ antialias: !fixedClock, preserveDrawingBuffer: fixedClock });
  renderer.setPixelRatio(fixedClock ? 1 : window.devicePixelRatio);
  renderer.setSize(sized ? width : window.innerWidth, sized ? height : window.innerHeight);
  $("view").appendChild(renderer.domElement);

  // EXT_meshopt_compression (aj.write(..., compression="meshopt")) needs three's decoder
  const gltf = await new GLTFLoader().setMeshoptDecoder(MeshoptDecoder).loadAsync(file);
  await loadAnalysis(gltf); // the jump map, loop table and weights live in the buffer
  let holder = null;
  gltf.scene.traverse((o) => {
    if (!holder && o.userData.assetjump && o.userData.assetjump.kind === "analysis") holder = o;
  });
  if (!holder) throw new Error(`${file}: no node with an assetjump analysis (userData.assetjump)`);
  const extras = holder.userData.assetjump;
  // the asset's own materials and textures stay; only meshes without a material get one,
  // since the glTF default material is fully metallic (dark without an environment map)
  const plain = new THREE.MeshStandardMaterial({
    color: 0xd9894a, roughness: 0.75, metalness: 0.0, side: THREE.DoubleSide,
  });
  gltf.scene.traverse((o) => {
    if (!o.isMesh) return;
    o.frustumCulled = false; // morphed parts leave their rest bounds
    if (!gltf.parser.associations.has(o.material)) o.material = plain;
  });

  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0x1d1f22);
  scene.add(gltf.scene);
  const box = new THREE.Box3().setFromObject(gltf.scene);
  const center = box.getCenter(new THREE.Vector3());
  const size = box.getSize(new THREE.Vector3()).length() || 1;
  scene.add(new THREE.HemisphereLight(0xffffff, 0x404040, 2.2));
  const sun = new THREE.DirectionalLight(0xffffff, 2.0);
  sun.position.copy(center).add(new THREE.Vector3(0.6, 1.2, 0.9).multiplyScalar(size));
  scene.add(sun);
  const grid = new THREE.GridHelper(size * 2, 20, 0x555555, 0x333333);
  grid.position.set(center.x, box.min.y, center.z);
  scene.add(grid);
  const aspect = renderer.domElement.width / renderer.domElement.height;
  const camera = new THREE.PerspectiveCamera(40, aspect, size / 100, size * 100);
  camera.position.copy(center).add(new THREE.Vector3(0.5, 0.25, 0.7).multiplyScalar(size));
  camera.lookAt(center);
  const controls = new OrbitControls(camera, renderer.domElement);
  controls.target.copy(center);
  controls.update();

  let simTime = 0;
  const options = {
    seed: parseSeed(params.get("seed") ?? config.seed ?? 0),
    blend: parseBlend(params.get("blend") ?? extras.player?.generateDefaults?.blend ?? 3),
    blendMode: params.get("mode") ?? "crossfade",
    schedule: params.get("schedule") || null,
    loopLength: params.get("loop") ? Number(params.get("loop")) : null,
  };
  if (fixedClock) options.clock = () => simTime;
  const player = createPlayer(gltf.scene, options); // every part mesh, one set of weights
  const mesh = player.meshes[0];
  window.__player = player;
  if (params.get("steer")) player.steer(params.get("steer"));

  // controls
  $("title").textContent = `assetjump · ${extras.name ?? file}`;
  $("seed").value = String(options.seed);
  $("blend").value = String(options.blend);
  $("mode").value = options.blendMode;
  $("schedule").value = options.schedule ?? "";
  $("loop").value = options.loopLength ?? "";
  const lengths = extras.loopTable?.lengths ?? [];
  $("loop").title = lengths.length
    ? `seamless loops of ${lengths[0]}..${lengths[lengths.length - 1]} frames (${lengths.length} lengths)`
    : "this analysis has no loops";
  for (const clip of player.clips) {
    const opt = document.createElement("option");
    opt.value = opt.textContent = clip.name;
    $("steer").appendChild(opt);
  }
  const guard = (fn) => (ev) => {
    try {
      $("error").textContent = "";
      fn(ev);
    } catch (err) {
      $("error").textContent = String(err.message || err);
    }
  };
  $("seed").addEventListener("change", guard(() => player.setSeed(parseSeed($("seed").value))));
  $("reseed").addEventListener("click", guard(() => {
    $("seed").value = String(Math.floor(Math.random() * 1e9));
    player.setSeed(parseSeed($("seed").value));
  }));
  $("steer").addEventListener("change", guard(() => player.steer($("steer").value || null)));
  $("loop").addEventListener("change", guard(() => {
    const v = $("loop").value.trim();
    if (v) $("steer").value = "";
    player.setLoop(v ? Number(v) : null);
  }));
  $("schedule").addEventListener("change", guard(() => {
    // setSchedule refuses a bad schedule before it changes anything, and ends steering
    player.setSchedule($("schedule").value.trim() || null);
    $("steer").value = "";
  }));
  const onBlend = guard(() => player.setBlend(parseBlend($("blend").value), $("mode").value));
  $("blend").addEventListener("change", onBlend);
  $("mode").addEventListener("change", onBlend);
  $("speed").addEventListener("change", guard(() => { player.speed = Number($("speed").value); }));
  window.addEventListener("resize", () => {
    if (sized) return;
    renderer.setSize(window.innerWidth, window.innerHeight);
    camera.aspect = window.innerWidth / window.innerHeight;
    camera.updateProjectionMatrix();
  });

  // frames per second over the last second of real time
  const stamps = [];
  let fps = 0;
  function frame() {
    const now = performance.now();
    stamps.push(now);
    while (stamps.length && stamps[0] < now - 1000) stamps.shift();
    fps = stamps.length > 1 ? (1000 * (stamps.length - 1)) / (now - stamps[0]) : 0;
    const st = player.update();
    controls.update();
    renderer.render(scene, camera);
    return st;
  }
  // timeline of the source frames: one band per clip, a marker on the frame shown
  const nFrames = extras.nFrames;
  const colours = ["#4f8fd6", "#d6874f", "#6fbf73", "#c36fbf", "#bfb36f", "#6fbfbf"];
  const bands = player.clips.map((cl, i) => {
    const d = document.createElement("div");
    d.className = "clip";
    d.title = cl.name;
    d.style.left = `${(100 * cl.start) / nFrames}%`;
    d.style.width = `calc(${(100 * (cl.stop - cl.start)) / nFrames}% - 1px)`;
    d.style.background = colours[i % colours.length];
    $("timeline").appendChild(d);
    return d;
  });
  function drawTimeline(st) {
    player.clips.forEach((cl, i) => bands[i].classList.toggle("on", cl.name === st.clip));
    $("marker").style.left = `calc(${(100 * (st.pathFrame + 0.5)) / nFrames}% - 1px)`;
    $("marker").classList.toggle("blend", st.sourceFrame < 0);
  }

  let lastText = 0;
  function showStats(st) {
    drawTimeline(st);
    const now = performance.now();
    if (now - lastText < 200) return;
    lastText = now;
    const src = st.sourceFrame < 0 ? `blend → ${st.pathFrame}` : String(st.sourceFrame);
    $("stats").textContent =
      `fps          ${fps.toFixed(1)}\n` +
      `time         ${st.time.toFixed(2)} s\n` +
      `output frame ${st.frame}\n` +
      `source frame ${src}\n` +
      `clip         ${st.clip ?? "-"}\n` +
      (player.loopLength ? `loop         ${player.loopLength} frames\n` : "") +
      `jumps        ${st.jumps}`;
  }

  if (!fixedClock) {
    renderer.setAnimationLoop(() => showStats(frame()));
    return;
  }
  // fixed clock: simulated time advances by exact steps, independent of the wall clock
  const duration = Number(params.get("duration") || 10);
  const tick = Number(params.get("tick") || 60);
  const samples = (params.get("samples") || "").split(",").filter(Boolean).map(Number);
  const times = [];
  for (let k = 0; k <= Math.round(duration * tick); k++) times.push(k / tick);
  for (const t of samples) if (!times.includes(t)) times.push(t);
  times.sort((a, b) => a - b);
  const got = [];
  const t0 = performance.now();
  for (let i = 0; i < times.length; i++) {
    simTime = times[i];
    const st = frame();
    if (samples.includes(simTime)) {
      got.push({ t: simTime, influences: Array.from(mesh.morphTargetInfluences),
                 parts: player.meshes.map((m) => Array.from(m.morphTargetInfluences)),
                 frame: st.frame, sourceFrame: st.sourceFrame, pathFrame: st.pathFrame });
    }
    if (i % 50 === 0) await new Promise((r) => setTimeout(r, 0));
  }
  showStats(player.state);
  $("stats").textContent += `\nsimulated    ${duration} s in ${(performance.now() - t0).toFixed(0)} ms`;
  window.__result = {
    ok: true, samples: got, steps: times.length, jumps: player.state.jumps,
    morphTargets: mesh.morphTargetInfluences.length, options: { ...player.options, clock: undefined },
    meshes: player.meshes.length, textured: player.meshes.filter((m) => m.material.map).length,
    stats: $("stats").textContent,
  };
}

main().catch((err) => {
  $("error").textContent = String(err && err.stack || err);
  window.__result = { ok: false, error: String(err && err.stack || err) };
});
