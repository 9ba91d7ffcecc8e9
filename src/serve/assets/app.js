// dexnet's viewer: the dataset table, one object's page (mesh, grasps, hand, SDF slice,
// similar objects, planning) and an experiment's plots. Everything it shows comes from /api/
// (the README lists the endpoints); mesh, grasp and SDF answers are binary typed arrays.
import * as THREE from '/assets/three.module.js';
import { OrbitControls } from '/assets/OrbitControls.js';

// What tests and scripts read: which page, whether it finished its first render, and when.
const state = { page: null, ready: false, firstRenderMs: null, errors: [], grasps: 0, shown: 0, topColor: null };
window.__dexnet = state;

const main = document.getElementById('main');
const el = (tag, attrs = {}, ...kids) => {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === 'class') e.className = v;
    else if (k.startsWith('on')) e.addEventListener(k.slice(2), v);
    else if (v !== null && v !== undefined) e.setAttribute(k, v);
  }
  for (const kid of kids) if (kid !== null && kid !== undefined) e.append(kid instanceof Node ? kid : String(kid));
  return e;
};
const fmt = (x, d = 3) => (x === null || x === undefined || Number.isNaN(x)) ? '–' : Number(x).toFixed(d);
const mb = (b) => (b / 1e6).toFixed(1) + ' MB';
const objectUrl = (key) => '/object?key=' + encodeURIComponent(key);

function showError(msg) {
  state.errors.push(String(msg));
  const e = document.getElementById('error');
  e.hidden = false;
  e.textContent = String(msg);
}

async function getJSON(url) {
  const r = await fetch(url);
  const j = await r.json().catch(() => ({ error: r.statusText }));
  if (!r.ok) throw new Error(j.error || r.statusText);
  return j;
}

// Parses the DXNARR01 payload (src/serve/payload.rs) into {header, arrays: {name: TypedArray}}.
async function getArrays(url) {
  const r = await fetch(url);
  if (!r.ok) {
    const j = await r.json().catch(() => ({ error: r.statusText }));
    throw new Error(j.error || r.statusText);
  }
  const buf = await r.arrayBuffer();
  const magic = new TextDecoder().decode(new Uint8Array(buf, 0, 8));
  if (magic !== 'DXNARR01') throw new Error(url + ': not a dexnet array payload');
  const h = new DataView(buf).getUint32(8, true);
  const header = JSON.parse(new TextDecoder().decode(new Uint8Array(buf, 12, h)));
  const start = Math.ceil((12 + h) / 8) * 8;
  const types = { f32: Float32Array, i32: Int32Array, u32: Uint32Array, u8: Uint8Array };
  const arrays = {};
  for (const a of header.arrays) {
    const n = a.shape.reduce((x, y) => x * y, 1);
    arrays[a.name] = new types[a.dtype](buf, start + a.offset, n);
  }
  return { header, arrays };
}

// P_F colour: red (0) through yellow to green (1); grey when unlabelled.
function pfColor(pf) {
  if (pf === null || pf === undefined || Number.isNaN(pf)) return new THREE.Color(0.6, 0.6, 0.6);
  return new THREE.Color().setHSL((Math.max(0, Math.min(1, pf)) * 120) / 360, 0.85, pf > 0.5 ? 0.4 : 0.5);
}
const pfCss = (pf) => '#' + pfColor(pf).getHexString();

// ---------------------------------------------------------------- the dataset page
async function datasetPage() {
  state.page = 'dataset';
  document.title = 'dexnet · objects';
  const stats = await getJSON('/api/stats');
  document.getElementById('where').textContent = stats.db + (stats.release ? ' · release ' + stats.release : '');
  const q = stats.pf;
  const cards = el('div', { class: 'cards', id: 'stats' },
    el('div', { class: 'card' }, el('b', {}, stats.objects), 'objects'),
    el('div', { class: 'card' }, el('b', {}, stats.grasps ?? '–'), 'grasps (' + (stats.labelled_grasps ?? '–') + ' labelled)'),
    el('div', { class: 'card' }, el('b', {}, Object.keys(stats.by_dataset || {}).length), 'datasets'),
    el('div', { class: 'card' }, el('b', {}, mb(stats.file_bytes || 0)), 'file, schema ' + stats.schema_version),
    el('div', { class: 'card' }, el('b', {}, stats.best_pf ? fmt(stats.best_pf.median) : '–'), 'median best P_F per object' + (q ? `; all grasps: median ${fmt(q.median)}, q1 ${fmt(q.q1)}, q3 ${fmt(q.q3)}` : '')),
    el('div', { class: 'card' }, el('b', {}, 'stages'),
      Object.entries(stats.stages || {}).map(([k, v]) => `${k} ${v}`).join(' · ')),
  );
  const query = { offset: 0, limit: 100, sort: 'key', order: 'asc', q: '', dataset: '', category: '', stage: '' };
  const input = el('input', { id: 'q', placeholder: 'filter keys', type: 'search' });
  const dsSel = el('select', { id: 'dataset' }, el('option', { value: '' }, 'all datasets'));
  const catSel = el('select', { id: 'category' }, el('option', { value: '' }, 'all categories'));
  const stSel = el('select', { id: 'stage' }, el('option', { value: '' }, 'any stage'),
    ...['mesh', 'sdf', 'grasps', 'quality', 'approaches', 'features', 'embedding', 'index'].map((s) => el('option', { value: s }, 'has ' + s)));
  const count = el('span', { class: 'muted', id: 'count' });
  const prev = el('button', { id: 'prev' }, '‹ previous');
  const next = el('button', { id: 'next' }, 'next ›');
  const cols = [['key', 'key'], ['dataset', 'dataset'], ['category', 'category'], ['stages', 'stages'], ['grasps', 'grasps'], ['best_pf', 'best P_F']];
  const head = el('tr', {}, ...cols.map(([k, label]) => el('th', { 'data-sort': k }, label)));
  const body = el('tbody', { id: 'rows' });
  const table = el('table', { id: 'objects' }, el('thead', {}, head), body);
  main.replaceChildren(cards, el('div', { class: 'filters' }, input, dsSel, catSel, stSel, prev, next, count), table);
  let filled = false;
  let seq = 0;
  async function load() {
    const my = ++seq;
    const params = new URLSearchParams(Object.entries(query).filter(([, v]) => v !== ''));
    const page = await getJSON('/api/objects?' + params);
    if (my !== seq) return;
    if (!filled) {
      for (const d of page.datasets) dsSel.append(el('option', { value: d }, d));
      for (const c of page.categories) catSel.append(el('option', { value: c }, c));
      filled = true;
    }
    body.replaceChildren(...page.objects.map((o) => el('tr', { 'data-key': o.key },
      el('td', {}, el('a', { href: objectUrl(o.key) }, o.key)),
      el('td', {}, o.dataset),
      el('td', {}, o.category ?? '–'),
      el('td', { title: o.stages.join(', ') }, o.stages.length + ' / 8'),
      el('td', { class: 'num' }, o.grasps ?? '–'),
      el('td', { class: 'num' }, o.best_pf === null ? '–' : el('span', { class: 'pf', style: 'background:' + pfCss(o.best_pf) }, fmt(o.best_pf))),
    )));
    const last = Math.min(page.offset + page.objects.length, page.matching);
    count.textContent = page.matching ? `${page.offset + 1}–${last} of ${page.matching}` + (page.matching !== page.total ? ` (of ${page.total})` : '') : 'no objects match';
    prev.disabled = page.offset === 0;
    next.disabled = last >= page.matching;
    for (const th of head.children) {
      th.classList.toggle('sorted', th.dataset.sort === query.sort);
      th.classList.toggle('desc', th.dataset.sort === query.sort && query.order === 'desc');
    }
    if (!state.ready) {
      state.ready = true;
      state.firstRenderMs = performance.now();
    }
  }
  const reload = () => { query.offset = 0; load().catch(showError); };
  let timer = null;
  input.addEventListener('input', () => { clearTimeout(timer); timer = setTimeout(() => { query.q = input.value; reload(); }, 150); });
  dsSel.addEventListener('change', () => { query.dataset = dsSel.value; reload(); });
  catSel.addEventListener('change', () => { query.category = catSel.value; reload(); });
  stSel.addEventListener('change', () => { query.stage = stSel.value; reload(); });
  prev.addEventListener('click', () => { query.offset = Math.max(0, query.offset - query.limit); load().catch(showError); });
  next.addEventListener('click', () => { query.offset += query.limit; load().catch(showError); });
  head.addEventListener('click', (ev) => {
    const k = ev.target.dataset.sort;
    if (!k) return;
    query.order = query.sort === k && query.order === 'asc' ? 'desc' : 'asc';
    query.sort = k;
    reload();
  });
  await load();
}

// ---------------------------------------------------------------- the object page
function kv(pairs) {
  return el('dl', { class: 'kv' }, ...pairs.flatMap(([k, v]) => [el('dt', {}, k), el('dd', {}, v)]));
}

async function objectPage(key) {
  state.page = 'object';
  document.title = 'dexnet · ' + key;
  document.getElementById('where').textContent = key;
  const [doc, mesh, grasps] = await Promise.all([
    getJSON('/api/object?key=' + encodeURIComponent(key)),
    getArrays('/api/mesh?key=' + encodeURIComponent(key)),
    getArrays('/api/grasps?key=' + encodeURIComponent(key)).catch((e) => ({ error: e })),
  ]);
  const view = el('div', { id: 'view' });
  const legend = el('div', { class: 'legend' }, 'P_F', el('div', { class: 'bar' }), el('div', {}, '0 … 1'));
  view.append(legend);
  const n = grasps.error ? 0 : grasps.header.n;
  state.grasps = n;
  const minPf = el('input', { id: 'min-pf', type: 'range', min: 0, max: 1, step: 0.01, value: 0 });
  const minPfOut = el('span', {}, '0.00');
  const count = el('input', { id: 'count', type: 'range', min: 0, max: n, step: 1, value: Math.min(n, 50) });
  const countOut = el('span', {}, String(Math.min(n, 50)));
  const handBox = el('input', { id: 'show-hand', type: 'checkbox', checked: '' });
  const controls = el('div', { class: 'controls' },
    el('label', {}, 'min P_F ', minPf, ' ', minPfOut),
    el('label', {}, 'show best ', count, ' ', countOut, ' of ' + n),
    el('label', {}, handBox, ' hand at the selected grasp'));
  const info = el('div', { id: 'grasp-info', class: 'muted' }, n ? 'click a grasp for its numbers' : (grasps.error ? String(grasps.error.message) : 'no grasps'));
  const hand = doc.gripper;
  const facts = kv([
    ['dataset', doc.dataset], ['category', doc.category ?? '–'], ['mesh', `${doc.vertices} vertices, ${doc.faces} faces, ${doc.watertight ? 'watertight' : 'open'}`],
    ['stages', doc.stages.join(', ')], ['grasps', `${doc.num_grasps}` + (doc.best_pf !== null ? `, best P_F ${fmt(doc.best_pf)}` : '')],
    ['gripper', hand ? `${hand.name} (opening ${fmt(hand.opening * 1000, 1)} mm, ${hand.angles} approach angles)` : 'ideal jaws (generic)'],
    ['source', doc.source],
  ]);
  const slicePanel = el('div', { class: 'panel', id: 'sdf-panel' }, el('h3', {}, 'SDF slice'));
  const planPanel = el('div', { class: 'panel', id: 'plan-panel' }, el('h3', {}, 'plan'));
  const similarPanel = el('div', { class: 'panel', id: 'similar-panel' }, el('h3', {}, 'similar objects'));
  main.replaceChildren(el('div', { class: 'object' },
    el('div', {}, view, controls, similarPanel),
    el('div', {}, el('div', { class: 'panel' }, el('h3', {}, key), facts), el('div', { class: 'panel' }, el('h3', {}, 'grasp'), info), slicePanel, planPanel)));

  // The scene: the mesh in its canonical frame (metres), lit; the grasps as jaws.
  const width = view.clientWidth || 800, height = view.clientHeight || 520;
  const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
  renderer.setPixelRatio(1);
  renderer.setSize(width, height);
  view.prepend(renderer.domElement);
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0x20242c);
  scene.add(new THREE.HemisphereLight(0xffffff, 0x404050, 1.6));
  const sun = new THREE.DirectionalLight(0xffffff, 1.8);
  scene.add(sun);
  const geom = new THREE.BufferGeometry();
  geom.setAttribute('position', new THREE.BufferAttribute(mesh.arrays.vertices, 3));
  geom.setIndex(new THREE.BufferAttribute(mesh.arrays.faces, 1));
  geom.computeVertexNormals();
  geom.computeBoundingSphere();
  const obj = new THREE.Mesh(geom, new THREE.MeshStandardMaterial({ color: 0xb8bcc6, roughness: 0.7, metalness: 0.0, side: THREE.DoubleSide }));
  scene.add(obj);
  const sphere = geom.boundingSphere;
  const radius = sphere.radius || 0.05;
  const camera = new THREE.PerspectiveCamera(35, width / height, radius / 100, radius * 100);
  camera.up.set(0, 0, 1);
  camera.position.copy(sphere.center).add(new THREE.Vector3(1.6, -2.2, 1.4).multiplyScalar(radius * 1.25));
  const orbit = new OrbitControls(camera, renderer.domElement);
  orbit.target.copy(sphere.center);
  orbit.update();
  const grips = new THREE.Group();
  scene.add(grips);
  let selected = -1;
  const render = () => { sun.position.copy(camera.position); renderer.render(scene, camera); };
  orbit.addEventListener('change', render);

  const A = grasps.arrays || {};
  const order = [...Array(n).keys()].sort((a, b) => {
    const pa = Number.isNaN(A.pf[a]) ? -1 : A.pf[a], pb = Number.isNaN(A.pf[b]) ? -1 : A.pf[b];
    return pb - pa || a - b;
  });
  const v3 = (arr, i) => new THREE.Vector3(arr[3 * i], arr[3 * i + 1], arr[3 * i + 2]);
  const pad = radius * 0.05;
  const boxGeom = new THREE.BoxGeometry(1, 1, 1);
  function handFrame(i) {
    if (!A.approach_direction || A.approach_best[i] < 0) return null;
    const x = v3(A.axis, i).normalize();
    const d = v3(A.approach_direction, i);
    const z = d.sub(x.clone().multiplyScalar(d.dot(x))).normalize();
    const y = new THREE.Vector3().crossVectors(z, x);
    return new THREE.Matrix4().makeBasis(x, y, z);
  }
  function drawGrasp(i, withHand) {
    const color = pfColor(A.pf[i]);
    const mat = new THREE.MeshBasicMaterial({ color });
    const g = new THREE.Group();
    g.userData.index = i;
    const c1 = new THREE.Vector3(A.contacts[6 * i], A.contacts[6 * i + 1], A.contacts[6 * i + 2]);
    const c2 = new THREE.Vector3(A.contacts[6 * i + 3], A.contacts[6 * i + 4], A.contacts[6 * i + 5]);
    const axis = c2.clone().sub(c1);
    const w = axis.length() || A.width[i];
    axis.normalize();
    const q = new THREE.Quaternion().setFromUnitVectors(new THREE.Vector3(1, 0, 0), axis);
    // Ideal jaws: a bar through both contacts, extended 15% each side, and a pad at each contact.
    const bar = new THREE.Mesh(boxGeom, mat);
    bar.scale.set(w * 1.3, pad * 0.12, pad * 0.12);
    bar.position.copy(c1).add(c2).multiplyScalar(0.5);
    bar.quaternion.copy(q);
    g.add(bar);
    for (const [c, s] of [[c1, -1], [c2, 1]]) {
      const p = new THREE.Mesh(boxGeom, mat);
      p.scale.set(pad * 0.25, pad, pad);
      p.position.copy(c).add(axis.clone().multiplyScalar(s * pad * 0.125));
      p.quaternion.copy(q);
      g.add(p);
    }
    // The hand at its best collision-free approach, when the approach stage knows its geometry.
    const R = handFrame(i);
    if (withHand && R && hand && hand.boxes.length && handBox.checked) {
      const tcp = new THREE.Vector3(...hand.tcp);
      const center = v3(A.center, i);
      const hmat = new THREE.MeshStandardMaterial({ color, transparent: true, opacity: 0.35, depthWrite: false });
      const rq = new THREE.Quaternion().setFromRotationMatrix(R);
      for (const b of hand.boxes) {
        const lo = new THREE.Vector3(...b.min), hi = new THREE.Vector3(...b.max);
        const m = new THREE.Mesh(boxGeom, hmat);
        m.scale.copy(hi.clone().sub(lo));
        m.position.copy(lo.add(hi).multiplyScalar(0.5).sub(tcp).applyMatrix4(R).add(center));
        m.quaternion.copy(rq);
        g.add(m);
      }
    }
    return g;
  }
  function redraw() {
    grips.clear();
    const lo = Number(minPf.value), k = Number(count.value);
    minPfOut.textContent = lo.toFixed(2);
    countOut.textContent = String(k);
    let shown = 0;
    for (const i of order) {
      if (shown >= k) break;
      const pf = A.pf[i];
      if (!(Number.isNaN(pf) ? lo === 0 : pf >= lo)) continue;
      grips.add(drawGrasp(i, i === selected));
      shown++;
    }
    if (selected >= 0 && !grips.children.some((g) => g.userData.index === selected)) grips.add(drawGrasp(selected, true));
    state.shown = shown;
    render();
  }
  function select(i) {
    selected = i;
    const ap = A.approach_free ? [
      ['free approaches', `${A.approach_free[i]} of ${grasps.header.approach_angles ?? '?'}` + (A.approach_best[i] >= 0 ? ` (best #${A.approach_best[i]}, clearance ${fmt(A.approach_clearance[i] * 1000, 1)} mm)` : ' (none free)')],
      ['fits the opening', A.fits[i] ? 'yes' : 'no'],
      ['P_F with the hand', fmt(A.hand_pf[i])],
    ] : [['approaches', 'not computed (ideal jaws)']];
    info.className = '';
    info.replaceChildren(kv([
      ['grasp id', A.id[i]], ['P_F', fmt(A.pf[i])], ['successes / samples', A.samples[i] >= 0 ? `${A.successes[i]} / ${A.samples[i]}` : '–'],
      ['epsilon', fmt(A.epsilon[i], 4)], ['width', fmt(A.width[i] * 1000, 1) + ' mm'], ...ap,
    ]));
    info.dataset.grasp = String(A.id[i]);
    redraw();
  }
  const ray = new THREE.Raycaster();
  renderer.domElement.addEventListener('click', (ev) => {
    const r = renderer.domElement.getBoundingClientRect();
    ray.setFromCamera(new THREE.Vector2(((ev.clientX - r.left) / r.width) * 2 - 1, -((ev.clientY - r.top) / r.height) * 2 + 1), camera);
    const hit = ray.intersectObjects(grips.children, true)[0];
    if (hit) { let o = hit.object; while (o && o.userData.index === undefined) o = o.parent; if (o) select(o.userData.index); }
  });
  minPf.addEventListener('input', redraw);
  count.addEventListener('input', redraw);
  handBox.addEventListener('change', redraw);
  state.select = (id) => { const i = [...A.id || []].indexOf(id); if (i >= 0) select(i); };
  if (n) select(order[0]); else redraw();
  if (n) state.topColor = pfColor(A.pf[order[0]]).toArray().map((c) => Math.round(c * 255));
  requestAnimationFrame(() => {
    state.ready = true;
    state.firstRenderMs = performance.now();
  });

  sdfSlice(slicePanel, key, doc);
  similarStrip(similarPanel, key);
  planForm(planPanel, key, A, select);
}

async function sdfSlice(panel, key, doc) {
  if (!doc.sdf) { panel.append(el('p', { class: 'muted' }, 'no SDF yet: run dexnet build')); return; }
  const d = doc.sdf.dim;
  const axis = el('select', { id: 'sdf-axis' }, ...['x (i)', 'y (j)', 'z (k)'].map((s, i) => el('option', { value: i, ...(i === 2 ? { selected: '' } : {}) }, s)));
  const index = el('input', { id: 'sdf-index', type: 'range', min: 0, max: d - 1, value: Math.floor(d / 2) });
  const out = el('span', {});
  const canvas = el('canvas', { id: 'slice', width: d, height: d });
  panel.append(el('div', { class: 'controls' }, el('label', {}, 'plane ', axis), el('label', {}, 'index ', index, ' ', out)), canvas,
    el('p', { class: 'muted' }, 'blue inside, red outside, black the zero level set'));
  let seq = 0;
  async function draw() {
    const my = ++seq;
    const s = await getArrays(`/api/sdf?key=${encodeURIComponent(key)}&axis=${axis.value}&index=${index.value}`);
    if (my !== seq) return;
    const v = s.arrays.values;
    const m = s.header.voxel_size * 6;
    out.textContent = `${index.value} (${fmt((s.header.origin[axis.value] + index.value * s.header.voxel_size) * 1000, 1)} mm)`;
    const ctx = canvas.getContext('2d');
    const img = ctx.createImageData(d, d);
    for (let a = 0; a < d; a++) for (let b = 0; b < d; b++) {
      const x = v[a * d + b];
      const t = Math.min(1, Math.abs(x) / m);
      const p = 4 * ((d - 1 - b) * d + a);
      const edge = (a + 1 < d && Math.sign(v[(a + 1) * d + b]) !== Math.sign(x)) || (b + 1 < d && Math.sign(v[a * d + b + 1]) !== Math.sign(x));
      const [r, g, bl] = edge ? [0, 0, 0] : x < 0 ? [255 * (1 - t) + 40 * t, 255 * (1 - t) + 90 * t, 255] : [255, 255 * (1 - t) + 80 * t, 255 * (1 - t) + 60 * t];
      img.data.set([r, g, bl, 255], p);
    }
    ctx.putImageData(img, 0, 0);
  }
  axis.addEventListener('change', () => draw().catch(showError));
  index.addEventListener('input', () => draw().catch(showError));
  await draw();
}

async function similarStrip(panel, key) {
  try {
    const res = await getJSON(`/api/similar?key=${encodeURIComponent(key)}&k=8`);
    panel.append(el('div', { class: 'strip', id: 'similar' }, ...res.neighbors.map((nb) => el('a', { href: objectUrl(nb.key), 'data-key': nb.key },
      el('img', { src: `/api/thumbnail?key=${encodeURIComponent(nb.key)}&size=128`, alt: nb.key }),
      el('div', {}, nb.key), el('div', { class: 'muted' }, 'distance ' + fmt(nb.distance))))));
  } catch (e) {
    panel.append(el('p', { class: 'muted' }, String(e.message)));
  }
}

function planForm(panel, key, A, select) {
  const policy = el('select', { id: 'plan-policy' }, ...['dexnet', 'thompson', 'uniform'].map((p) => el('option', { value: p }, p)));
  const iters = el('input', { id: 'plan-iterations', type: 'number', min: 1, max: 20000, value: 500, style: 'width:6em' });
  const seed = el('input', { id: 'plan-seed', type: 'number', min: 0, value: 0, style: 'width:4em' });
  const run = el('button', { id: 'plan-run' }, 'run');
  const out = el('div', { id: 'plan-out' });
  panel.append(el('div', { class: 'controls' }, policy, el('label', {}, 'iterations ', iters), el('label', {}, 'seed ', seed), run), out);
  run.addEventListener('click', async () => {
    run.disabled = true;
    out.replaceChildren(el('p', { class: 'muted' }, 'planning…'));
    try {
      const res = await getJSON(`/api/plan?key=${encodeURIComponent(key)}&policy=${policy.value}&iterations=${iters.value}&seed=${seed.value}`);
      out.replaceChildren(curve(res.curve, res.iterations), el('table', { id: 'plan-grasps' },
        el('thead', {}, el('tr', {}, el('th', {}, 'grasp'), el('th', {}, 'LCB'), el('th', {}, 'mean'), el('th', {}, 'stored P_F'))),
        el('tbody', {}, ...res.grasps.map((g) => el('tr', { onclick: () => state.select(g.id) },
          el('td', {}, '#' + g.id), el('td', { class: 'num' }, fmt(g.lcb)), el('td', { class: 'num' }, fmt(g.mean)), el('td', { class: 'num' }, fmt(g.stored_pf)))))),
        el('p', { class: 'muted' }, `${res.policy}, ${res.candidates} candidates, ${res.neighbors.length} prior objects, ${fmt(res.seconds * 1000, 0)} ms`));
      if (res.grasps.length) state.select(res.grasps[0].id);
      state.plan = res;
    } catch (e) {
      out.replaceChildren(el('p', { class: 'muted' }, String(e.message)));
    }
    run.disabled = false;
  });
}

// The convergence curve: the chosen grasp's stored P_F (and its posterior LCB) per iteration.
function curve(points, iterations) {
  const W = 480, H = 180, L = 40, B = 24;
  const ns = 'http://www.w3.org/2000/svg';
  const svg = document.createElementNS(ns, 'svg');
  svg.setAttribute('viewBox', `0 0 ${W} ${H}`);
  svg.setAttribute('class', 'curve');
  const x = (t) => L + ((W - L - 8) * Math.log(t)) / Math.log(Math.max(2, iterations));
  const y = (v) => H - B - (H - B - 8) * v;
  const path = (key, color) => {
    const pts = points.filter((p) => p[key] !== null && p[key] !== undefined);
    if (!pts.length) return;
    const p = document.createElementNS(ns, 'polyline');
    p.setAttribute('points', pts.map((q) => `${x(q.iteration).toFixed(1)},${y(q[key]).toFixed(1)}`).join(' '));
    p.setAttribute('fill', 'none');
    p.setAttribute('stroke', color);
    p.setAttribute('stroke-width', '2');
    svg.append(p);
  };
  for (const v of [0, 0.5, 1]) {
    const t = document.createElementNS(ns, 'text');
    t.setAttribute('x', 4); t.setAttribute('y', y(v) + 4); t.setAttribute('font-size', 11);
    t.textContent = v.toFixed(1);
    svg.append(t);
  }
  const lbl = document.createElementNS(ns, 'text');
  lbl.setAttribute('x', L); lbl.setAttribute('y', H - 6); lbl.setAttribute('font-size', 11);
  lbl.textContent = `iteration (log, 1 to ${iterations}): stored P_F of the chosen grasp (green), its 75% LCB (blue)`;
  svg.append(lbl);
  path('stored_pf', '#1f9d55');
  path('lcb', '#2456c9');
  return svg;
}

// ---------------------------------------------------------------- the experiment page
async function experimentPage() {
  state.page = 'experiment';
  document.title = 'dexnet · experiment';
  const ex = await getJSON('/api/experiment');
  document.getElementById('where').textContent = ex.dir;
  const imgs = ex.files.filter((f) => /\.(svg|png)$/.test(f.name));
  const rest = ex.files.filter((f) => !/\.(svg|png)$/.test(f.name));
  main.replaceChildren(el('div', { class: 'plots', id: 'plots' },
    ...imgs.map((f) => el('figure', {}, el('img', { src: '/api/experiment/file?name=' + encodeURIComponent(f.name), alt: f.name }), el('figcaption', {}, f.name)))),
  el('ul', {}, ...rest.map((f) => el('li', {}, el('a', { href: '/api/experiment/file?name=' + encodeURIComponent(f.name) }, f.name), ` (${f.bytes} bytes)`))));
  state.ready = true;
  state.firstRenderMs = performance.now();
}

const params = new URLSearchParams(location.search);
const route = location.pathname === '/object' && params.get('key') ? () => objectPage(params.get('key'))
  : location.pathname === '/experiment' ? experimentPage : datasetPage;
route().catch((e) => { showError(e.message || e); state.ready = true; state.failed = true; });
